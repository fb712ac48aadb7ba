"""How much a tracked contour point can be trusted, and what happens when it cannot.

Every tracked point carries a confidence in [0, 1]: the product of the
evidence terms that hold it where it is,

* the dense flow's forward-backward consistency
  (:func:`fauna_usd.contours.dense.flow_confidence`; 1 where no dense flow
  carried the point),
* the edge strength under the snapped point (:func:`edge_confidence`),
* the match of the appearance on the snake's two sides with what was
  learned (``side``: a hook for the side-appearance term of the snapping;
  1 until it is given).

A point whose confidence falls below its snake's ``fauna:lostThreshold`` is
*lost* (:func:`lost_points`): the solve gives it no weight, preview draws it
as lost, and in the next frame it is re-acquired from the model's prediction
(its anchor, :func:`fauna_usd.contours.carry.carry_with_model`) or, with no
model, from the motion of its snake's confident points (:func:`follow_found`),
then snapped; it is found again when the evidence returns.

Points are image pixels (x right, y down, origin at the top-left corner of
the top-left pixel), arrays ``(K, 2)``. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from .forces import bilinear_gradient

__all__ = ["EDGE_HALF", "edge_confidence", "follow_found", "lost_points", "point_confidence"]

#: Edge energy (prepared energy, 1 at the frame's strongest edge) at which
#: :func:`edge_confidence` is 0.5.
EDGE_HALF = 0.05


def edge_confidence(energy: np.ndarray, points: np.ndarray, *, half: float = EDGE_HALF) -> np.ndarray:
    """``e / (e + half)`` (K,), ``e`` the bilinear edge energy under each point.

    Parameters
    ----------
    energy : ndarray (H, W)
        :attr:`fauna_usd.prep.Prepared.energy` (0..1, 1 at the strongest edge).
    points : ndarray (K, 2)
        Pixels.
    half : float, keyword-only
        Energy at which the confidence is 0.5 (:data:`EDGE_HALF`).
    """
    e, _ = bilinear_gradient(energy, np.asarray(points, float).reshape(-1, 2))
    e = np.clip(np.asarray(e, float), 0.0, None)
    return e / (e + half)


def point_confidence(flow=None, edge=None, side=None, *, n: int | None = None) -> np.ndarray:
    """The product of the given evidence terms (each (K,) in [0, 1]; None: 1).

    ``n`` is the point count when every term is None.
    """
    terms = [np.asarray(t, float) for t in (flow, edge, side) if t is not None]
    if not terms:
        return np.ones(int(n or 0))
    out = np.ones_like(terms[0])
    for t in terms:
        out = out * np.clip(t, 0.0, 1.0)
    return out


def lost_points(confidence: np.ndarray, threshold: float) -> np.ndarray:
    """Which points are lost: ``confidence < threshold`` (K,) bool."""
    return np.asarray(confidence, float) < float(threshold)


def follow_found(
    prev_points: np.ndarray, moved: np.ndarray, lost: np.ndarray, weights: np.ndarray | None = None
) -> np.ndarray:
    """Lost points re-acquired without a model: they move with their snake.

    Each point that was lost at the previous frame takes the weighted mean
    displacement (``weights``, e.g. the confidences; default equal) of the
    snake's points that were not, instead of its own carried motion (which
    the lost point's evidence does not support). With no found point the
    points are returned as carried.

    Parameters
    ----------
    prev_points, moved : ndarray (K, 2)
        The points at the previous frame and carried to this one, pixels.
    lost : ndarray (K,) bool
        Lost at the previous frame.
    weights : ndarray (K,), optional
    """
    lost = np.asarray(lost, bool)
    found = ~lost
    out = np.array(moved, float)
    if not lost.any() or not found.any():
        return out
    w = np.ones(len(out)) if weights is None else np.clip(np.asarray(weights, float), 0, None)
    w = w[found] + 1e-9
    d = (out[found] - prev_points[found]) * w[:, None]
    out[lost] = prev_points[lost] + d.sum(axis=0) / w.sum()
    return out
