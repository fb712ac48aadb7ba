"""USD side of ``fauna-usd synth`` and ``snake-auto``: set-up inputs in bulk, the truth stage.

Thin wrappers over the one writer of each input: whole key poses through
:func:`fauna_usd.stage.keys.write_key`, fsnakes with their switches through
:func:`fauna_usd.stage.snakes.add_snake`, anchors through
:func:`fauna_usd.stage.anchors.write_anchors`. :func:`write_truth` and
:func:`read_truth_info` write and read a synthetic shot's ``truth.usda``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, Vt

from ..errors import InputError
from .anchors import write_anchors
from .keys import write_key
from .metadata import author_stage_metadata
from .model_io import read_model, write_model, write_poses
from .shot import SNAKES_PRIM, Shot
from .snakes import add_snake
from .usd_errors import usd_errors


def write_key_poses(
    layer: Sdf.Layer, paths: list, times, root_positions: np.ndarray, rotations: np.ndarray, segments=None
) -> None:
    """Whole key poses at ``times`` in ``layer`` (:func:`fauna_usd.stage.keys.write_key`).

    ``root_positions`` ``(K, 3)`` are the root's xformOp:translate values;
    ``rotations`` ``(K, N, 4)`` (x, y, z, w); ``segments`` limits the keyed segments.
    """
    segs = range(len(paths)) if segments is None else segments
    for k, t in enumerate(times):
        write_key(
            layer,
            paths,
            float(t),
            rotations={i: rotations[k, i] for i in segs},
            root_translate=root_positions[k],
        )


def write_snake_frame(
    shot: Shot,
    layer: Sdf.Layer,
    name: str,
    frame: int,
    points_xy,
    *,
    segment: str | None = None,
    switches: dict | None = None,
) -> None:
    """User points of snake ``name`` at ``frame`` (creating the snake), pixels ``(P, 2)``.

    ``switches`` sets ``fauna:translate`` / ``fauna:inPlane`` / ``fauna:outOfPlane``
    from the keys ``translate``, ``in_plane``, ``out_of_plane``.
    """
    add_snake(
        shot.stage,
        layer,
        name,
        frame,
        points_xy,
        plate_size=(shot.plane.width, shot.plane.height),
        frames=list(shot.frames),
        units_per_pixel=shot.plane.units_per_pixel,
        segment=segment,
    )
    if switches:
        spec = layer.GetPrimAtPath(Sdf.Path(SNAKES_PRIM).AppendChild(name))
        for key, attr in (
            ("translate", "fauna:translate"),
            ("in_plane", "fauna:inPlane"),
            ("out_of_plane", "fauna:outOfPlane"),
        ):
            if key in switches:
                a = (
                    spec.attributes[attr]
                    if attr in spec.attributes
                    else Sdf.AttributeSpec(spec, attr, Sdf.ValueTypeNames.Bool, Sdf.VariabilityUniform)
                )
                a.default = bool(switches[key])


def set_anchors(
    layer: Sdf.Layer, snake_name: str, frame: int, segments, positions: np.ndarray, segment_names
) -> Sdf.Path:
    """Anchors of ``snake_name`` at anchor frame ``frame`` in ``layer``
    (:func:`fauna_usd.stage.anchors.write_anchors`)."""
    return write_anchors(layer, snake_name, frame, segments, positions, segment_names)


@usd_errors("cannot write the truth layer")
def write_truth(path: Path, model, frames, root_x, rots, *, fps, info: dict) -> None:
    """Write the ground-truth stage ``path`` of a synthetic shot (a stage of its own).

    Parameters
    ----------
    path : Path
        The ``truth.usda`` to create.
    model : fauna_usd.kinematics.Model
        Authored as ``/Truth`` (the defaultPrim).
    frames : ndarray of int, shape (T,)
        Shot frames (time codes) of the poses.
    root_x, rots : ndarray, shapes (T, 3) and (T, N, 4)
        Root xformOp:translate values (world units, metres: ``metersPerUnit = 1``)
        and local rotations (x, y, z, w) at ``frames``.
    fps : float
        Frame rate, frames per second (time codes per second alike).
    info : dict
        The ``fauna:truth`` customLayerData (:func:`read_truth_info`); its
        ``offset`` is a sequence of 3 floats, stored as a ``Gf.Vec3d``; the
        optional ``lengthScales`` / ``widthScales`` (per segment of ``model``,
        the factors of a body with other proportions than the shot's model,
        ``fauna-usd synth --proportions``) are stored as ``double[]``.
    """
    stage = Usd.Stage.CreateNew(str(path))
    author_stage_metadata(stage, meters_per_unit=1.0, fps=fps, start=int(frames[0]), end=int(frames[-1]))
    prim = write_model(stage, model, "/Truth")
    stage.SetDefaultPrim(prim)
    paths = read_model(prim)[1]
    layer = stage.GetRootLayer()
    write_poses(layer, paths, frames, root_x, rots)
    info = dict(info, offset=Gf.Vec3d(*info["offset"]))
    for k in ("lengthScales", "widthScales"):
        if k in info:
            info[k] = Vt.DoubleArray([float(v) for v in info[k]])
    layer.customLayerData = {"fauna:truth": info}
    layer.documentation = (
        "Ground truth of a synthetic fauna_usd shot (fauna-usd synth): the "
        "model's poses at every shot frame. Not part of the shot's layer stack."
    )
    layer.Save()


def read_truth_info(path) -> dict:
    """The ``fauna:truth`` customLayerData of a truth.usda (source, start, step, offset, ...).

    ``offset`` comes back as a list of 3 floats, world units (metres).
    """
    layer = Sdf.Layer.FindOrOpen(str(path))
    if layer is None:
        raise InputError(f"{path}: cannot open the truth layer")
    info = dict(layer.customLayerData.get("fauna:truth", {}))
    for k in ("offset", "lengthScales", "widthScales"):
        if k in info:
            info[k] = [float(v) for v in info[k]]
    return info
