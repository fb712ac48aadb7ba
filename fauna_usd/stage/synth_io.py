"""USD writers for set-up inputs authored by ``fauna-usd synth`` and ``snake-auto``.

Key poses (``fauna:keyRotation`` / ``fauna:keyTranslation`` on the segments),
FaunaSnake prims with user points, and their FaunaAnchors, authored as sparse
time samples on the edit target (the shot's setup or corrections layer).

Interim: the shared writers (``fauna_usd/stage/keys.py``, ``snakes.py``,
``anchors.py``) are being written by other rooms; these private writers
follow the same schema and will be replaced by them.
"""
from __future__ import annotations

import numpy as np
from pxr import Gf, Usd, UsdGeom, Vt

from ..projection import ImagePlane
from .shot import SNAKES_PRIM


def _quatf(q) -> Gf.Quatf:
    x, y, z, w = (float(v) for v in q)
    return Gf.Quatf(w, x, y, z)


def write_key_poses(stage: Usd.Stage, paths: list, times, root_positions: np.ndarray,
                    rotations: np.ndarray, segments=None) -> None:
    """Author key poses on the edit target.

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


def define_snake(stage: Usd.Stage, name: str, plane: ImagePlane, *, segment: str = "",
                 translate: bool = True, in_plane: bool = True, out_of_plane: bool = False,
                 points_xy: np.ndarray | None = None) -> Usd.Prim:
    """Define ``/Shot/Snakes/<name>`` (FaunaSnake) with its fsnake settings.

    ``points_xy`` (pixels) gives the default BasisCurves points that draw the
    snake in usdview (on the plate, Z = 0).
    """
    prim = stage.DefinePrim(f"{SNAKES_PRIM}/{name}", "FaunaSnake")
    curves = UsdGeom.BasisCurves(prim)
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    prim.GetAttribute("fauna:segment").Set(segment)
    prim.GetAttribute("fauna:translate").Set(bool(translate))
    prim.GetAttribute("fauna:inPlane").Set(bool(in_plane))
    prim.GetAttribute("fauna:outOfPlane").Set(bool(out_of_plane))
    if points_xy is not None:
        w = plane.pixels_to_world(np.asarray(points_xy, float)).astype(np.float32)
        curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(w))
        curves.CreateCurveVertexCountsAttr(Vt.IntArray([len(w)]))
        lo, hi = w.min(axis=0), w.max(axis=0)
        curves.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
        curves.CreateWidthsAttr(Vt.FloatArray([2.0 * plane.units_per_pixel]))
        curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    return prim


def set_user_points(snake: Usd.Prim, frame: int, points_xy: np.ndarray) -> None:
    """``fauna:userPoints`` at ``frame``, pixels ``(P, 2)``."""
    a = np.asarray(points_xy, np.float32).reshape(-1, 2)
    snake.GetAttribute("fauna:userPoints").Set(Vt.Vec2fArray.FromNumpy(a), Usd.TimeCode(float(frame)))


def set_anchors(snake: Usd.Prim, frame: int, segment_names, positions: np.ndarray) -> Usd.Prim:
    """The snake's ``Anchors`` child (FaunaAnchors) at anchor frame ``frame``.

    ``positions`` ``(P, 3)`` are in the named segments' frames, world units.
    """
    path = snake.GetPath().AppendChild("Anchors")
    stage = snake.GetStage()
    prim = stage.GetPrimAtPath(path)
    if not prim or prim.GetTypeName() != "FaunaAnchors":
        prim = stage.DefinePrim(path, "FaunaAnchors")
    t = Usd.TimeCode(float(frame))
    prim.GetAttribute("fauna:segments").Set(Vt.TokenArray(list(segment_names)), t)
    prim.GetAttribute("fauna:positions").Set(
        Vt.Vec3fArray.FromNumpy(np.asarray(positions, np.float32).reshape(-1, 3)), t)
    return prim


def read_key_poses(stage: Usd.Stage, paths: list) -> tuple[dict, tuple | None]:
    """Merged key poses: ``({segment index: (times, quats)}, (times, root positions) or None)``.

    Root positions are ``fauna:keyTranslation`` values (xformOp:translate, rest offset included).
    """
    from .sparse import sparse_samples

    rk = {}
    for i, p in enumerate(paths):
        s = sparse_samples(stage.GetPrimAtPath(p).GetAttribute("fauna:keyRotation"))
        if s:
            ts = np.array(list(s), float)
            qs = np.array([[q.GetImaginary()[0], q.GetImaginary()[1], q.GetImaginary()[2], q.GetReal()]
                           for q in s.values()], float)
            rk[i] = (ts, qs)
    s = sparse_samples(stage.GetPrimAtPath(paths[0]).GetAttribute("fauna:keyTranslation"))
    tk = (np.array(list(s), float), np.array([tuple(v) for v in s.values()], float)) if s else None
    return rk, tk

