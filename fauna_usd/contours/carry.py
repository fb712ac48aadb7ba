"""Carrying a snake to the next frame with the model (the propagation "model").

Pure numpy. Pixels are image pixels (x right, y down, origin at the top-left
corner of the top-left pixel); world positions are those of
:mod:`fauna_usd.kinematics` (X right, Y up, Z toward the viewer).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..kinematics import to_world
from .params import polyline_normals

if TYPE_CHECKING:
    from ..projection import ImagePlane

__all__ = ["anchor_world", "carry_with_model"]


def anchor_world(world_rot: np.ndarray, world_pos: np.ndarray, segments, local, *,
                 plate_depth: float) -> np.ndarray:
    """World positions of anchors at a pose (paper section 3.4).

    Parameters
    ----------
    world_rot, world_pos : ndarray, shapes (N, 3, 3) and (N, 3)
        World frames of the segments (:func:`fauna_usd.kinematics.forward_kinematics`).
    segments : array_like of int, shape (K,)
        Segment of each anchor; a negative index is the world segment.
    local : array_like, shape (K, 3)
        Anchor positions in their segment's frame, world units; world-segment
        anchors are given in world coordinates.
    plate_depth : float
        World Z of the plate: world-segment anchors sit on it.

    Returns
    -------
    ndarray, shape (K, 3)
        World units.
    """
    segs = np.asarray(segments, int)
    out = np.array(local, float)
    body = segs >= 0
    if np.any(body):
        out[body] = to_world(world_rot, world_pos, segs[body], out[body])
    out[~body, 2] = plate_depth
    return out


def carry_with_model(prev_points: np.ndarray, anchors: tuple, prev_frames: tuple,
                     pred_frames: tuple, plane: ImagePlane, *, plate_depth: float,
                     flow_points: np.ndarray | None = None) -> np.ndarray:
    """A snake's points carried from the previous frame by its anchors' motion.

    Optical flow is reliable only across an edge (the aperture problem): along
    a smooth edge it lets points slide. So each point takes the flow's motion
    along the snake's normal there (:func:`polyline_normals` of the previous
    points) and its anchor's image motion (previous solve -> predicted pose)
    along the snake's tangent. Without flow, the anchors' motion is taken in
    both directions.

    Parameters
    ----------
    prev_points : ndarray, shape (K, 2)
        The snake's points at the previous frame, pixels.
    anchors : tuple (segments (K,) int, local (K, 3))
        The snake's anchors (see :func:`anchor_world`), one per point.
    prev_frames, pred_frames : tuple (world_rot (N, 3, 3), world_pos (N, 3))
        Segment world frames of the previous frame's solve and of the pose
        predicted for this frame.
    plane : fauna_usd.projection.ImagePlane
        Pixels <-> world; points are kept on the plate (0..width, 0..height).
    plate_depth : float
        World Z of the plate (world-segment anchors).
    flow_points : ndarray, shape (K, 2), optional
        The snake's points carried by optical flow, pixels.

    Returns
    -------
    ndarray, shape (K, 2)
        Pixels.
    """
    a0 = plane.world_to_pixels(anchor_world(*prev_frames, *anchors, plate_depth=plate_depth))
    a1 = plane.world_to_pixels(anchor_world(*pred_frames, *anchors, plate_depth=plate_depth))
    d_model = a1 - a0
    if flow_points is None:
        moved = prev_points + d_model
    else:
        normal = polyline_normals(prev_points)
        tangent = np.stack([normal[:, 1], -normal[:, 0]], axis=1)
        d_flow = flow_points - prev_points
        moved = (prev_points + np.sum(d_flow * normal, axis=1, keepdims=True) * normal
                 + np.sum(d_model * tangent, axis=1, keepdims=True) * tangent)
    return np.clip(moved, 0.0, [plane.width, plane.height])
