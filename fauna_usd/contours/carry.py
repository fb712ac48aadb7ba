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

__all__ = ["FLOW_FLOOR_PX", "MODEL_SIGMA_PX", "anchor_world", "carry_with_model", "flow_weight"]

#: Uncertainty of a perfectly consistent dense flow, pixels (1 sigma): the
#: flow's own noise where its forward-backward error is zero.
FLOW_FLOOR_PX = 0.5
#: Uncertainty of the anchors' predicted image motion, pixels (1 sigma), before
#: the previous solve's residual at the point is added to it.
MODEL_SIGMA_PX = 2.0


def flow_weight(flow_error, model_sigma) -> np.ndarray:
    """Weight (K,) in [0, 1] of the flow against the model, by inverse variances.

    The flow's variance is ``FLOW_FLOOR_PX**2 + flow_error**2`` (its
    forward-backward error, pixels; ``inf`` gives weight 0: the model wins),
    the model's ``model_sigma**2`` (pixels).
    """
    e = np.asarray(flow_error, float)
    vf = FLOW_FLOOR_PX**2 + np.where(np.isfinite(e), e, np.inf) ** 2
    vm = np.asarray(model_sigma, float) ** 2
    return np.where(np.isfinite(vf), vm / (vm + vf), 0.0)


def anchor_world(
    world_rot: np.ndarray, world_pos: np.ndarray, segments, local, *, plate_depth: float
) -> np.ndarray:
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


def carry_with_model(
    prev_points: np.ndarray,
    anchors: tuple,
    prev_frames: tuple,
    pred_frames: tuple,
    plane: ImagePlane,
    *,
    plate_depth: float,
    flow_points: np.ndarray | None = None,
    flow_error: np.ndarray | None = None,
    model_sigma=MODEL_SIGMA_PX,
    lost: np.ndarray | None = None,
    along_weight: float = 1.0,
    along_share: np.ndarray | None = None,
) -> np.ndarray:
    """A snake's points carried from the previous frame by its anchors' motion.

    A point-wise optical flow (Lucas-Kanade, ``flow_points`` without
    ``flow_error``) is reliable only across an edge (the aperture problem):
    along a smooth edge it lets points slide. So each point takes the flow's
    motion along the snake's normal there (:func:`polyline_normals` of the
    previous points) and its anchor's image motion (previous solve ->
    predicted pose) along the snake's tangent. Without flow, the anchors'
    motion is taken in both directions.

    With ``flow_error`` (the dense flow's forward-backward error,
    :mod:`fauna_usd.contours.dense`) neither alone decides: across the snake
    the motion is the flow's and the anchors' blended by :func:`flow_weight`
    (inverse variances, weight ``w``), so where the flow is inconsistent
    (occlusion, blur, a surface leaving the view) the model's prediction
    wins, and where the model is unsure (``model_sigma`` large) the flow
    does. Along the snake the same inverse-variance weighing, the flow's
    variance there its variance across divided by ``along_share`` (the
    image's structure along the snake against across it, the aperture
    problem), times ``along_weight``. A dense, pyramidal flow sees the
    moving region (a limb's ends, its texture), not only the edge under the
    point, so along the edge it measures what the prediction can only
    extrapolate: a crouch, a jump, a limb turning toward the camera are
    motions along most of the body's outline, and the prediction (the keys
    plus the last correction) does not know them.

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
    flow_error : ndarray, shape (K,), optional
        Forward-backward error of ``flow_points``, pixels.
    model_sigma : float or ndarray (K,)
        Uncertainty of the anchors' image motion, pixels (1 sigma; default
        :data:`MODEL_SIGMA_PX`); used with ``flow_error``.
    lost : ndarray of bool, shape (K,), optional
        Points lost at the previous frame (:mod:`fauna_usd.contours.confidence`):
        they are re-acquired from the model's prediction, placed where the
        predicted pose puts their anchors (P = A, as in an anchor frame).
    along_weight : float
        With ``flow_error``: a factor, 0..1, on the dense flow's weight along
        the snake (``fauna:flowAlong``, default 1; 0: along the snake the
        anchors' motion alone, as for a point-wise flow).
    along_share : ndarray (K,), optional
        With ``flow_error``: per point, how well the image fixes motion along
        the snake against across it, 0..1
        (:meth:`fauna_usd.contours.dense.DenseFlow.along_share`); the flow's
        variance along the snake is its variance across divided by it (a
        straight edge of even colour, 0: the anchors' motion alone; a corner
        or texture, 1: as across). None: 1.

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
        across = np.sum(d_flow * normal, axis=1)
        along = np.sum(d_model * tangent, axis=1)
        if flow_error is not None:
            w = flow_weight(flow_error, model_sigma)
            across = w * across + (1.0 - w) * np.sum(d_model * normal, axis=1)
            if along_weight > 0:
                if along_share is None:
                    wa = along_weight * w
                else:  # the flow's variance along the snake is its variance across / the share:
                    # the same weight as the model's sigma times sqrt(share) gives (0 for share 0)
                    r = np.clip(np.asarray(along_share, float), 0.0, 1.0)
                    wa = along_weight * flow_weight(flow_error, np.asarray(model_sigma, float) * np.sqrt(r))
                along = wa * np.sum(d_flow * tangent, axis=1) + (1.0 - wa) * along
        moved = prev_points + across[:, None] * normal + along[:, None] * tangent
    if lost is not None and np.any(lost):
        lost = np.asarray(lost, bool)
        moved[lost] = a1[lost]
    return np.clip(moved, 0.0, [plane.width, plane.height])
