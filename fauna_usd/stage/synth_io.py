"""Set-up inputs authored by ``fauna-usd synth`` and ``snake-auto``, in bulk.

Thin wrappers over the one writer of each input: whole key poses through
:func:`fauna_usd.stage.keys.write_key`, fsnakes with their switches through
:func:`fauna_usd.stage.snakes.add_snake`, anchors through
:func:`fauna_usd.stage.anchors.write_anchors`.
"""
from __future__ import annotations

import numpy as np
from pxr import Sdf

from .anchors import write_anchors
from .keys import write_key
from .shot import SNAKES_PRIM, Shot
from .snakes import add_snake


def write_key_poses(layer: Sdf.Layer, paths: list, times, root_positions: np.ndarray,
                    rotations: np.ndarray, segments=None) -> None:
    """Whole key poses at ``times`` in ``layer`` (:func:`fauna_usd.stage.keys.write_key`).

    ``root_positions`` ``(K, 3)`` are the root's xformOp:translate values;
    ``rotations`` ``(K, N, 4)`` (x, y, z, w); ``segments`` limits the keyed segments.
    """
    segs = range(len(paths)) if segments is None else segments
    for k, t in enumerate(times):
        write_key(layer, paths, float(t), rotations={i: rotations[k, i] for i in segs},
                  root_translate=root_positions[k])


def write_snake_frame(shot: Shot, layer: Sdf.Layer, name: str, frame: int, points_xy, *,
                      segment: str | None = None, switches: dict | None = None) -> None:
    """User points of snake ``name`` at ``frame`` (creating the snake), pixels ``(P, 2)``.

    ``switches`` sets ``fauna:translate`` / ``fauna:inPlane`` / ``fauna:outOfPlane``
    from the keys ``translate``, ``in_plane``, ``out_of_plane``.
    """
    add_snake(shot.stage, layer, name, frame, points_xy,
              plate_size=(shot.plane.width, shot.plane.height), frames=list(shot.frames),
              units_per_pixel=shot.plane.units_per_pixel, segment=segment)
    if switches:
        spec = layer.GetPrimAtPath(Sdf.Path(SNAKES_PRIM).AppendChild(name))
        for key, attr in (("translate", "fauna:translate"), ("in_plane", "fauna:inPlane"),
                          ("out_of_plane", "fauna:outOfPlane")):
            if key in switches:
                a = spec.attributes[attr] if attr in spec.attributes else Sdf.AttributeSpec(
                    spec, attr, Sdf.ValueTypeNames.Bool, Sdf.VariabilityUniform)
                a.default = bool(switches[key])


def set_anchors(layer: Sdf.Layer, snake_name: str, frame: int, segments, positions: np.ndarray,
                segment_names) -> Sdf.Path:
    """Anchors of ``snake_name`` at anchor frame ``frame`` in ``layer``
    (:func:`fauna_usd.stage.anchors.write_anchors`)."""
    return write_anchors(layer, snake_name, frame, segments, positions, segment_names)
