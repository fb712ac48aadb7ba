"""Rules on the stage metadata, the plate, its preparation settings and its frame files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from ...errors import FaunaError
from ._findings import Finding, _capped, _error, _finite, _fmt, _from_error

#: Upper bounds the gate adds to :class:`fauna_usd.prep.PrepSettings` (which checks the
#: lower ones), by ``fauna:prep:*`` attribute: beyond them a typo would make every frame's
#: preparation crawl (a median aperture of 10001 px) or wash the image out.
PREP_MAX = {
    "fauna:prep:median": 255,
    "fauna:prep:blurSigma": 100.0,
    "fauna:prep:gamma": 100.0,
    "fauna:prep:cannyThresholds": 1000.0,
    "fauna:prep:matteWeight": 100.0,
}


def _metadata_rule(stage: Usd.Stage) -> list:
    out = []
    site = stage.GetRootLayer().identifier
    if UsdGeom.GetStageUpAxis(stage) != UsdGeom.Tokens.y or not stage.HasAuthoredMetadata("upAxis"):
        out.append(Finding("error", "metadata", site, 'upAxis must be authored as "Y"'))
    if not stage.HasAuthoredMetadata("metersPerUnit"):
        out.append(Finding("error", "metadata", site, "metersPerUnit is not authored"))
    for key in ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode"):
        if not stage.HasAuthoredMetadata(key):
            out.append(Finding("error", "metadata", site, f"{key} is not authored"))
    if stage.GetTimeCodesPerSecond() != stage.GetFramesPerSecond():
        out.append(
            Finding(
                "error",
                "metadata",
                site,
                f"timeCodesPerSecond {stage.GetTimeCodesPerSecond()} differs from "
                f"framesPerSecond {stage.GetFramesPerSecond()}",
            )
        )
    if not stage.GetDefaultPrim():
        out.append(Finding("error", "metadata", site, "defaultPrim is not set"))
    return out


def _plate_rule(stage: Usd.Stage) -> list:
    from ..shot import PLATE_PRIM

    prim = stage.GetPrimAtPath(PLATE_PRIM)
    if not prim or prim.GetTypeName() != "FaunaImagePlane":
        what = f"a {prim.GetTypeName() or 'typeless'} prim" if prim else "no prim"
        return [_error("plate", PLATE_PRIM, f"{what}, expected a FaunaImagePlane")]
    out = []
    res = prim.GetAttribute("fauna:resolution").Get()
    if res is None or res[0] <= 0 or res[1] <= 0:
        out.append(
            _error(
                "plate",
                f"{PLATE_PRIM}.fauna:resolution",
                f"is {None if res is None else tuple(res)}, expected width, height > 0",
            )
        )
    upp = _finite(prim.GetAttribute("fauna:unitsPerPixel").Get())
    if upp is None or not np.isfinite(upp) or upp <= 0:
        out.append(
            _error(
                "plate",
                f"{PLATE_PRIM}.fauna:unitsPerPixel",
                f"is {prim.GetAttribute('fauna:unitsPerPixel').Get()}, expected a finite number > 0",
            )
        )
    depth = _finite(prim.GetAttribute("fauna:depth").Get())
    if depth is None or not np.isfinite(depth):
        out.append(_error("plate", f"{PLATE_PRIM}.fauna:depth", "is not a finite number"))
    fps = prim.GetAttribute("fauna:framesPerSecond").Get()
    if fps != stage.GetTimeCodesPerSecond():
        out.append(
            _error(
                "plate",
                f"{PLATE_PRIM}.fauna:framesPerSecond",
                f"{fps} differs from the stage's timeCodesPerSecond {stage.GetTimeCodesPerSecond()}",
            )
        )
    attr = prim.GetAttribute("fauna:frame")
    times = attr.GetTimeSamples()
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    if [int(t) for t in times] != list(range(start, end + 1)) or any(t != int(t) for t in times):
        out.append(
            _error(
                "plate",
                attr.GetPath(),
                f"time samples {list(times[:3])}... do not cover every frame {start}..{end}, one sample each",
            )
        )
    wrong = [t for t in times if attr.Get(t) is not None and not isinstance(attr.Get(t), Sdf.AssetPath)]
    if wrong:
        return out + [
            Finding(
                "error",
                "frames",
                f"{prim.GetPath()}.fauna:frame",
                f"expected an asset path, found {attr.Get(wrong[0])!r}",
                int(wrong[0]),
            )
        ]
    missing = [
        t for t in times if attr.Get(t) is not None and not Path(attr.Get(t).resolvedPath or "").is_file()
    ]
    if missing:
        out.append(
            _error(
                "frames",
                attr.GetPath(),
                f"{len(missing)} frame files do not exist (first at frame "
                f"{int(missing[0])}: {attr.Get(missing[0]).path})",
                missing[0],
            )
        )
    return out


def _prep_rule(stage: Usd.Stage) -> list:
    from ..shot import PLATE_PRIM
    from ..snakes import prep_settings

    prim = stage.GetPrimAtPath(PLATE_PRIM)
    if not prim or prim.GetTypeName() != "FaunaImagePlane":
        return []
    try:
        prep_settings(prim)
    except (FaunaError, TypeError, ValueError) as exc:
        return [_from_error("prep", PLATE_PRIM, exc)]
    out = []
    for name, hi in PREP_MAX.items():
        v = _finite(prim.GetAttribute(name).Get())
        if v is not None and np.any(v > hi):
            out.append(_error("prep", f"{PLATE_PRIM}.{name}", f"got {_fmt(v)}, expected at most {hi:g}"))
    return out


def frame_problem(path: Path, width: int, height: int) -> str | None:
    """What is wrong with the frame file ``path`` for a ``width`` x ``height`` plate, or None.

    Cheap for PNG and JPEG (the header and the file's last bytes); other
    formats are decoded in full.
    """
    import OpenImageIO as oiio

    from ...images import read_image

    if not path.is_file():
        return f"{path}: the frame file does not exist"
    size = path.stat().st_size
    if size == 0:
        return f"{path}: the frame file is empty (0 bytes)"
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        return f"{path}: not a readable image ({' '.join(oiio.geterror().split()) or 'unknown format'})"
    spec = inp.spec()
    inp.close()
    if (spec.width, spec.height) != (width, height):
        return (
            f"{path}: the frame is {spec.width}x{spec.height}, expected {width}x{height} "
            "(the plate's fauna:resolution)"
        )
    suffix = path.suffix.lower()
    if suffix in (".png", ".jpg", ".jpeg"):
        with open(path, "rb") as fh:
            fh.seek(max(0, size - 32))
            tail = fh.read()
        if suffix == ".png" and not tail.endswith(b"IEND\xaeB`\x82"):
            return f"{path}: truncated ({size} bytes, no PNG IEND chunk at the end)"
        if suffix != ".png" and b"\xff\xd9" not in tail:
            return f"{path}: truncated ({size} bytes, no JPEG end-of-image marker)"
        return None
    try:
        read_image(path)
    except FaunaError as exc:
        return str(exc)
    return None


def _frames_rule(stage: Usd.Stage) -> list:
    from ..shot import PLATE_PRIM

    prim = stage.GetPrimAtPath(PLATE_PRIM)
    if not prim or prim.GetTypeName() != "FaunaImagePlane":
        return []
    res = prim.GetAttribute("fauna:resolution").Get()
    if res is None:
        return []
    attr = prim.GetAttribute("fauna:frame")
    out = []
    for t in attr.GetTimeSamples():
        asset = attr.Get(t)
        if asset is None or not asset.path:
            out.append(_error("frames", attr.GetPath(), "no frame file", t))
            continue
        if not asset.resolvedPath or not Path(asset.resolvedPath).is_file():
            continue  # reported once by the plate rule, with their count
        problem = frame_problem(Path(asset.resolvedPath), int(res[0]), int(res[1]))
        if problem:
            out.append(_error("frames", attr.GetPath(), problem, t))
    return _capped(out)


def _matte_rule(stage: Usd.Stage) -> list:
    """The optional ``fauna:matte``: time samples at frames of the plate, plate-sized files."""
    from ..mattes_io import MATTE_ATTR
    from ..shot import PLATE_PRIM

    prim = stage.GetPrimAtPath(PLATE_PRIM)
    if not prim or prim.GetTypeName() != "FaunaImagePlane":
        return []
    attr = prim.GetAttribute(MATTE_ATTR)
    if not attr or not attr.HasAuthoredValue():
        return []
    times = attr.GetTimeSamples()
    if not times:
        return [
            _error("matte", attr.GetPath(), "has a value but no time samples (one per frame with a matte)")
        ]
    res = prim.GetAttribute("fauna:resolution").Get()
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    out = []
    for t in times:
        asset = attr.Get(t)
        if t != int(t) or not start <= t <= end:
            out.append(_error("matte", attr.GetPath(), f"a sample at {t:g}, not a frame {start}..{end}", t))
        elif not isinstance(asset, Sdf.AssetPath):
            out.append(_error("matte", attr.GetPath(), f"expected an asset path, found {asset!r}", t))
        elif not asset.path:
            out.append(_error("matte", attr.GetPath(), "no matte file", t))
        elif not asset.resolvedPath or not Path(asset.resolvedPath).is_file():
            out.append(_error("matte", attr.GetPath(), f"the matte file {asset.path} does not exist", t))
        elif res is not None:
            problem = frame_problem(Path(asset.resolvedPath), int(res[0]), int(res[1]))
            if problem:
                out.append(_error("matte", attr.GetPath(), "matte: " + problem, t))
    return _capped(out)
