"""Anchoring contour points to model segments (paper section 3.4).

Pure numpy. In an anchor frame each contour point ``P`` (world units, on
the plate plane: X right, Y up) is attached either to the segment whose
projected longitudinal axis is nearest to it, or to a designated segment.
The anchor ``A`` takes the X and Y of the point and the Z of the nearest
location on the segment's longitudinal axis, and is stored in the
segment's frame, so it moves with the segment in later frames, until the
next anchor frame. Points can also be anchored to the world (camera)
segment :data:`WORLD` (section 3.6): their anchor is the point itself,
``(X, Y, 0)`` in world coordinates.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .kinematics import Hierarchy

#: Segment index of the world (camera) segment (section 3.6).
WORLD = -1
#: Entry of a ``designated`` array meaning "the nearest segment".
NEAREST = -2


def _check_frames(hierarchy: Hierarchy, world_rot, world_pos):
    n = len(hierarchy)
    world_rot = np.asarray(world_rot, dtype=float)
    world_pos = np.asarray(world_pos, dtype=float)
    if world_rot.shape != (n, 3, 3) or world_pos.shape != (n, 3):
        raise InputError(
            f"segment frames must have shapes ({n}, 3, 3) and ({n}, 3) "
            f"(forward_kinematics of one pose), got {world_rot.shape} and "
            f"{world_pos.shape}"
        )
    return world_rot, world_pos


def axis_segments(
    hierarchy: Hierarchy, world_rot: np.ndarray, world_pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World start and end points ``(N, 3)`` of every longitudinal axis.

    The axis of segment ``s`` runs from its origin ``O_s`` to
    ``O_s + length_s * R_s @ axis_s`` (world units).
    """
    world_rot, world_pos = _check_frames(hierarchy, world_rot, world_pos)
    ends = world_pos + np.einsum("nij,nj->ni", world_rot, hierarchy.axes) * hierarchy.lengths[:, None]
    return world_pos, ends


def _project_on_axes(starts, ends, points_xy):
    """Parameter ``t (P, S)`` in [0, 1] of the nearest projected axis location and distances."""
    a = starts[None, :, :2]
    d = (ends - starts)[None, :, :2]
    p = points_xy[:, None, :]
    dd = np.sum(d * d, axis=-1)
    t = np.sum((p - a) * d, axis=-1) / np.where(dd > 0, dd, 1.0)
    t = np.where(dd > 0, np.clip(t, 0.0, 1.0), 0.0)
    near = a + t[..., None] * d
    dist = np.linalg.norm(p - near, axis=-1)
    return t, dist


def make_anchors(
    hierarchy: Hierarchy,
    world_rot: np.ndarray,
    world_pos: np.ndarray,
    points_xy: np.ndarray,
    *,
    designated: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Anchor contour points to segments in an anchor frame (section 3.4).

    Parameters
    ----------
    hierarchy : Hierarchy
    world_rot, world_pos : ndarray, shapes (N, 3, 3) and (N, 3)
        Segment frames at the anchor frame's pose (:func:`forward_kinematics`).
    points_xy : ndarray, shape (P, 2)
        Contour points in world units on the plate plane (world X, Y).
    designated : ndarray of int, shape (P,), optional
        Segment per point: a segment index, :data:`WORLD` (-1) for the world
        (camera) segment, or :data:`NEAREST` (-2) for the nearest segment.
        None (default) anchors every point to its nearest segment.

    Returns
    -------
    segments : ndarray of int, shape (P,)
        Anchor segment per point (:data:`WORLD` for the world).
    local : ndarray, shape (P, 3)
        Anchor positions in the anchor segment's frame, world units; for
        :data:`WORLD` points the world position ``(X, Y, 0)``.

    Notes
    -----
    "Nearest" is the 2D distance from the point to the projection on the
    image plane (Z dropped) of the segment's longitudinal axis, a line
    segment from the segment origin to ``origin + length * axis``; segments
    of length 0 are never nearest (they can still be designated: their
    anchor then takes the Z of their origin). The anchor is
    ``(P_x, P_y, Z)`` with ``Z`` the world Z of the nearest axis location,
    carried into the segment frame.
    """
    world_rot, world_pos = _check_frames(hierarchy, world_rot, world_pos)
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
        raise InputError(f"points_xy must be finite, shape (P, 2), got shape {pts.shape}")
    n, p = len(hierarchy), len(pts)
    if designated is None:
        seg = np.full(p, NEAREST, dtype=int)
    else:
        seg = np.asarray(designated).astype(int).reshape(-1)
        if len(seg) != p:
            raise InputError(f"designated has {len(seg)} entries for {p} points")
        bad = seg[(seg < NEAREST) | (seg >= n)]
        if len(bad):
            raise InputError(f"designated segment {bad[0]} is not in [0, {n}), WORLD (-1) or NEAREST (-2)")
    starts, ends = axis_segments(hierarchy, world_rot, world_pos)
    t, dist = _project_on_axes(starts, ends, pts)
    nearest = seg == NEAREST
    if np.any(nearest):
        usable = hierarchy.lengths > 0
        if not np.any(usable):
            raise InputError("no segment has a positive length to anchor to")
        d = np.where(usable[None, :], dist[nearest], np.inf)
        seg[nearest] = np.argmin(d, axis=1)
    local = np.zeros((p, 3))
    on_model = seg >= 0
    s = seg[on_model]
    ts = t[np.flatnonzero(on_model), s]
    z = starts[s, 2] + ts * (ends[s, 2] - starts[s, 2])
    world = np.column_stack([pts[on_model], z])
    local[on_model] = np.einsum("pji,pj->pi", world_rot[s], world - world_pos[s])
    local[~on_model, :2] = pts[~on_model]
    return seg, local


def anchor_world(
    hierarchy: Hierarchy,
    world_rot: np.ndarray,
    world_pos: np.ndarray,
    segments: np.ndarray,
    local: np.ndarray,
    *,
    world_motion: tuple | None = None,
) -> np.ndarray:
    """World positions ``(P, 3)`` of anchors at a pose.

    Parameters
    ----------
    hierarchy : Hierarchy
    world_rot, world_pos : ndarray, shapes (N, 3, 3) and (N, 3)
        Segment frames of the pose (:func:`forward_kinematics`).
    segments : ndarray of int, shape (P,)
        Anchor segments (:data:`WORLD` allowed).
    local : ndarray, shape (P, 3)
        Anchors in their segment frames, world units.
    world_motion : tuple, optional
        ``(translation (2,), angle)`` of the world segment (world units,
        radians about world Z at the plate origin) applied to
        :data:`WORLD` anchors; default: the world does not move.
    """
    world_rot, world_pos = _check_frames(hierarchy, world_rot, world_pos)
    seg = np.asarray(segments, dtype=int).reshape(-1)
    loc = np.asarray(local, dtype=float).reshape(len(seg), 3)
    if np.any((seg < WORLD) | (seg >= len(hierarchy))):
        raise InputError(
            f"anchor segments must be in [-1, {len(hierarchy)}), got "
            f"{seg[(seg < WORLD) | (seg >= len(hierarchy))][0]}"
        )
    out = loc.copy()
    m = seg >= 0
    out[m] = np.einsum("pij,pj->pi", world_rot[seg[m]], loc[m]) + world_pos[seg[m]]
    if world_motion is not None and np.any(~m):
        (tx, ty), ang = world_motion
        c, s = np.cos(ang), np.sin(ang)
        x, y = loc[~m, 0], loc[~m, 1]
        out[~m, 0] = c * x - s * y + tx
        out[~m, 1] = s * x + c * y + ty
    return out
