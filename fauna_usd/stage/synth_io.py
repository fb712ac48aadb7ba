"""USD writers for set-up inputs authored by ``fauna-usd synth`` and ``snake-auto``.

Key poses (``fauna:keyRotation`` / ``fauna:keyTranslation`` on the segments),
fsnakes (through :func:`fauna_usd.stage.snakes.add_snake`) with their fsnake
switches, and their anchors (FaunaAnchors at ``/Shot/Anchors/<snake>``, beside
the snakes), authored as sparse time samples on a layer of the shot.

Interim: the key and anchor writers of the solver room (``stage/keys.py``,
``stage/anchors.py``) are not on main yet; these follow the same schema and
are to be replaced by them.
"""
from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from .shot import ANCHORS_PRIM, SNAKES_PRIM, Shot, anchors_path
from .snakes import add_snake


def _quatf(q) -> Gf.Quatf:
    x, y, z, w = (float(v) for v in q)
    return Gf.Quatf(w, x, y, z)


def write_key_poses(stage: Usd.Stage, paths: list, times, root_positions: np.ndarray,
                    rotations: np.ndarray, segments=None) -> None:
    """Author key poses on the stage's edit target.

    Parameters
    ----------
    paths : list of Sdf.Path
        Segment prim paths in hierarchy order.
    times : array_like, shape (K,)
        Key frames (time codes).
    root_positions : ndarray, shape (K, 3)
        ``fauna:keyTranslation`` of the root: its xformOp:translate value
        (world position of the root joint, rest offset included), world units.
    rotations : ndarray, shape (K, N, 4)
        ``fauna:keyRotation`` per segment, (x, y, z, w), segment in parent frame.
    segments : sequence of int, optional
        Only key these segments (default all).
    """
    segs = range(len(paths)) if segments is None else segments
    for i in segs:
        attr = stage.GetPrimAtPath(paths[i]).GetAttribute("fauna:keyRotation")
        for t, q in zip(times, rotations[:, i]):
            attr.Set(_quatf(q), Usd.TimeCode(float(t)))
    attr = stage.GetPrimAtPath(paths[0]).GetAttribute("fauna:keyTranslation")
    for t, v in zip(times, root_positions):
        attr.Set(Gf.Vec3f(*(float(x) for x in v)), Usd.TimeCode(float(t)))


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


def set_anchors(stage: Usd.Stage, snake_name: str, frame: int, segment_names,
                positions: np.ndarray) -> Usd.Prim:
    """Anchors of ``snake_name`` at anchor frame ``frame`` on the stage's edit target.

    ``positions`` ``(P, 3)`` are in the named segments' frames, world units.
    """
    scope = stage.GetPrimAtPath(ANCHORS_PRIM)
    if not scope or not scope.IsDefined():
        UsdGeom.Scope.Define(stage, ANCHORS_PRIM)
    path = anchors_path(snake_name)
    prim = stage.GetPrimAtPath(path)
    if not prim or prim.GetTypeName() != "FaunaAnchors":
        prim = stage.DefinePrim(path, "FaunaAnchors")
    prim.GetRelationship("fauna:snake").SetTargets(
        [Sdf.Path(SNAKES_PRIM).AppendChild(snake_name)])
    t = Usd.TimeCode(float(frame))
    prim.GetAttribute("fauna:segments").Set(Vt.TokenArray(list(segment_names)), t)
    prim.GetAttribute("fauna:positions").Set(
        Vt.Vec3fArray.FromNumpy(np.asarray(positions, np.float32).reshape(-1, 3)), t)
    return prim
