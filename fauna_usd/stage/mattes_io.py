"""A shot's mattes on the stage: ``fauna:matte`` on the plate prim, files under ``SHOT/mattes/``.

``fauna:matte`` (schemas/schema.usda, FaunaImagePlane) is a time-sampled
asset attribute authored in setup.usda: the matte file of each frame that
has one, relative to the layer (``./mattes/matte.0001.png``). fauna_usd
reads only a frame's own sample (a frame without one has no matte, even
though USD would hold the previous sample there), so a roto may cover part
of the shot. Nothing requires a matte: without ``fauna:matte`` every verb
works as before.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
from pxr import Sdf

from .layout import PLATE_PRIM

MATTE_ATTR = "fauna:matte"
#: Folder of the shot's matte files.
MATTES_DIR = "mattes"


def matte_file_name(frame: int, pad: int = 4, suffix: str = ".png") -> str:
    """``mattes/matte.0001.png``: the shot-relative name of frame ``frame``'s matte."""
    return f"{MATTES_DIR}/matte.{int(frame):0{pad}d}{suffix}"


def copy_matte_files(shot_dir: Path, files: list, frames: range) -> list[str]:
    """Hard-link (or copy) ``files[k]`` (frame ``frames[k]``) into ``shot_dir/mattes``; the shot-relative names."""
    (Path(shot_dir) / MATTES_DIR).mkdir(exist_ok=True)
    pad = max(4, len(str(frames.stop - 1)))
    names = []
    for f, src in zip(frames, files):
        name = matte_file_name(f, pad, Path(src).suffix.lower())
        dst = Path(shot_dir) / name
        if dst.exists():
            dst.unlink()
        try:
            os.link(src, dst)
        except OSError:
            shutil.copyfile(src, dst)
        names.append(name)
    return names


def author_mattes(layer: Sdf.Layer, names: dict) -> None:
    """Author ``fauna:matte`` = ``./NAME`` at each frame of ``names`` ({frame: shot-relative name}) in ``layer``.

    Earlier samples in ``layer`` are replaced (the attribute holds this set only).
    """
    spec = layer.GetPrimAtPath(PLATE_PRIM) or Sdf.CreatePrimInLayer(layer, PLATE_PRIM)
    path = Sdf.Path(PLATE_PRIM).AppendProperty(MATTE_ATTR)
    attr = layer.GetAttributeAtPath(path)
    if attr is None:
        attr = Sdf.AttributeSpec(spec, MATTE_ATTR, Sdf.ValueTypeNames.Asset)
    with Sdf.ChangeBlock():
        for t in layer.ListTimeSamplesForPath(path):
            layer.EraseTimeSample(path, t)
        for f, name in sorted(names.items()):
            layer.SetTimeSample(path, float(f), Sdf.AssetPath(f"./{name}"))


def matte_paths(shot) -> dict[int, Path]:
    """``{frame: absolute matte file}`` of every integer frame with its own ``fauna:matte`` sample."""
    attr = shot.plate_prim.GetAttribute(MATTE_ATTR)
    if not attr or not attr.HasAuthoredValue():
        return {}
    out = {}
    for t in attr.GetTimeSamples():
        if t != int(t):
            continue
        asset = attr.Get(t)
        if not isinstance(asset, Sdf.AssetPath) or not asset.path:
            continue
        if asset.resolvedPath:
            out[int(t)] = Path(asset.resolvedPath)
        else:
            layer = attr.GetPropertyStack(t)[0].layer
            out[int(t)] = Path(layer.ComputeAbsolutePath(asset.path))
    return out


def read_shot_matte(shot, frame: int, paths: dict | None = None) -> np.ndarray | None:
    """The matte of ``frame`` as float32 ``(H, W)`` 0..1, or None when the frame has none.

    Raises
    ------
    PlateError
        When the file is missing, unreadable or not the plate's size (naming file and frame).
    """
    from ..errors import PlateError
    from ..mattes.files import read_matte

    paths = matte_paths(shot) if paths is None else paths
    p = paths.get(int(frame))
    if p is None:
        return None
    m = read_matte(p)
    if m.shape != (shot.plane.height, shot.plane.width):
        raise PlateError(
            f"{p}: the matte of frame {frame} is {m.shape[1]}x{m.shape[0]}, expected "
            f"{shot.plane.width}x{shot.plane.height} (the plate's fauna:resolution)"
        )
    return m


def prepare_shot_frame(shot, frame: int, rgb: np.ndarray | None = None):
    """:func:`fauna_usd.prep.prepare` of the plate at ``frame`` with the plate's settings, and its matte's edges.

    The one preparation of snap, ``snake auto`` and the tracker's reference
    frames: :func:`fauna_usd.prep.add_matte_edges` with ``fauna:prep:matteWeight``
    when the frame has a matte, else the plain preparation.
    """
    from ..prep import add_matte_edges, prepare
    from .snake_params import prep_settings

    settings = prep_settings(shot.plate_prim)
    prepared = prepare(shot.read_frame(frame) if rgb is None else rgb, settings)
    return add_matte_edges(prepared, read_shot_matte(shot, frame), settings)


def write_setup_mattes(shot_dir: Path, names: dict) -> None:
    """Author ``fauna:matte`` ({frame: shot-relative name}) in ``shot_dir/setup.usda`` and save it.

    For a shot being built (ingest) or under the shot's write lock.
    """
    from .layer_files import save_layer_atomically

    layer = Sdf.Layer.FindOrOpen(str(Path(shot_dir) / "setup.usda"))
    author_mattes(layer, names)
    save_layer_atomically(layer)


def _swap_in(shot, tmp: Path) -> None:
    """Replace ``SHOT/mattes`` by the folder ``tmp`` (beside it)."""
    final = shot.dir / MATTES_DIR
    old = shot.dir / f".{MATTES_DIR}.old-{os.getpid()}"
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)


def store_shot_mattes(shot, mattes, *, progress=None) -> int:
    """Write ``mattes`` (iterable of ``(frame, (H, W) 0..1)``) as the shot's mattes; the count.

    The files are written to a temporary folder beside ``SHOT/mattes`` and
    swapped in when all are written; ``fauna:matte`` in setup.usda then names
    exactly them. Call under the shot's write lock.
    """
    from ..errors import PlateError
    from ..mattes.files import write_matte

    tmp = Path(shot.dir) / f".{MATTES_DIR}.new-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    size = (shot.plane.height, shot.plane.width)
    pad = max(4, len(str(shot.frames.stop - 1)))
    names = {}
    try:
        for k, (f, m) in enumerate(mattes):
            if np.shape(m) != size:
                raise PlateError(f"the matte of frame {f} is {np.shape(m)}, expected (H, W) = {size}")
            name = matte_file_name(f, pad)
            write_matte(tmp / Path(name).name, m)
            names[int(f)] = name
            if progress:
                progress(k + 1, len(shot.frames))
        _swap_in(shot, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _author_and_save(shot, names)
    return len(names)


def import_shot_mattes(shot, pattern) -> int:
    """Copy a matte sequence (every frame of the shot, :func:`fauna_usd.mattes.files.find_mattes`) in; the count."""
    from ..mattes.files import find_mattes

    files = find_mattes(pattern, shot.frames, (shot.plane.width, shot.plane.height))
    tmp = Path(shot.dir) / f".{MATTES_DIR}.new-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir()
        names = copy_matte_files(tmp, files, shot.frames)
        for n in names:  # copy_matte_files wrote tmp/mattes/NAME
            os.replace(tmp / n, tmp / Path(n).name)
        (tmp / MATTES_DIR).rmdir()
        _swap_in(shot, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _author_and_save(shot, dict(zip(shot.frames, names)))
    return len(names)


def clear_shot_mattes(shot) -> int:
    """Remove the shot's mattes (``fauna:matte`` in setup.usda and ``SHOT/mattes``); how many frames had one."""
    n = len(matte_paths(shot))
    layer = shot.layer("setup")
    spec = layer.GetPrimAtPath(PLATE_PRIM)
    if spec is not None and MATTE_ATTR in spec.attributes:
        spec.RemoveProperty(spec.attributes[MATTE_ATTR])
        shot.save("setup")
    shutil.rmtree(Path(shot.dir) / MATTES_DIR, ignore_errors=True)
    return n


def set_matte_weight(shot, weight: float) -> None:
    """Author ``fauna:prep:matteWeight`` on the plate in setup.usda (checked by PrepSettings)."""
    from ..prep import PrepSettings

    PrepSettings(matte_weight=float(weight))
    with shot.editing("setup"):
        shot.plate_prim.GetAttribute("fauna:prep:matteWeight").Set(float(weight))
    shot.save("setup")


def _author_and_save(shot, names: dict) -> None:
    author_mattes(shot.layer("setup"), names)
    shot.save("setup")
