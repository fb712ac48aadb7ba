"""The world (camera) segment's motion on the plate (paper 3.6).

World frame: X right, Y up, Z the plate normal toward the viewer, world
units; angles in radians about world Z at the plate origin, positive from
+X toward +Y.
"""

from __future__ import annotations

import numpy as np

from ._matrices import _rot2
from ._robust import robust_weights


def fit_world_motion(
    anchors_xy: np.ndarray, targets_xy: np.ndarray, weights: np.ndarray, *, rotate: bool = True
) -> tuple[np.ndarray, float]:
    """Weighted 2D rigid motion taking world anchors to targets (section 3.6).

    Closed form (weighted Procrustes): the angle about world Z at the plate
    origin and the translation minimising ``sum w |R a + t - p|^2``.

    Parameters
    ----------
    anchors_xy : ndarray, shape (P, 2)
        World anchors ``a`` on the plate (X, Y), world units.
    targets_xy : ndarray, shape (P, 2)
        Their contour points ``p`` in this frame (X, Y), world units.
    weights : ndarray, shape (P,)
        Non-negative weights ``w``.
    rotate : bool
        Fit the rotation too (default); False: translation only.

    Returns
    -------
    translation : ndarray, shape (2,)
        ``t``, world units (zeros when no weight is positive).
    angle : float
        Radians (0 when ``rotate`` is False or fewer than 2 weighted points).
    """
    w = np.asarray(weights, dtype=float)
    sw = w.sum()
    if sw <= 0:
        return np.zeros(2), 0.0
    ca = (w[:, None] * anchors_xy).sum(0) / sw
    cp = (w[:, None] * targets_xy).sum(0) / sw
    ang = 0.0
    if rotate:
        a = anchors_xy - ca
        p = targets_xy - cp
        s = np.sum(w * (a[:, 0] * p[:, 1] - a[:, 1] * p[:, 0]))
        c = np.sum(w * (a[:, 0] * p[:, 0] + a[:, 1] * p[:, 1]))
        if abs(s) + abs(c) > 0:
            ang = float(np.arctan2(s, c))
    cs, sn = np.cos(ang), np.sin(ang)
    t = cp - np.array([cs * ca[0] - sn * ca[1], sn * ca[0] + cs * ca[1]])
    return t, ang


def _solve_world(
    aw: np.ndarray,
    pw: np.ndarray,
    ww: np.ndarray,
    *,
    use_t: bool,
    use_r: bool,
    max_passes: int,
    tol: float,
    rkw: dict,
) -> tuple[np.ndarray, float]:
    """The world motion ``(translation (2,), angle)`` from the world points, robustly.

    Repeats :func:`fit_world_motion` with robust weights (one group,
    ``rkw`` as for :func:`robust_weights`) re-estimated from the residuals
    until the fit moves no world anchor by more than ``tol`` (world units)
    or after ``max_passes`` fits. ``aw``, ``pw`` ``(W, 2)``: world anchors
    and targets; ``ww (W,)``: caller weights. ``use_t`` / ``use_r``: whether
    some pulling point drives the translation / the rotation; with the
    rotation only, it is about the plate origin and the translation is 0.
    """
    w_t, w_ang = np.zeros(2), 0.0
    w_rob = np.ones(len(aw))
    for _ in range(int(max_passes)):
        t_new, a_new = fit_world_motion(aw, pw, ww * w_rob, rotate=use_r)
        if not use_t:  # rotation only: about the plate origin
            t_new = np.zeros(2)
            if use_r:
                s = np.sum(ww * w_rob * (aw[:, 0] * pw[:, 1] - aw[:, 1] * pw[:, 0]))
                c = np.sum(ww * w_rob * np.sum(aw * pw, axis=1))
                a_new = float(np.arctan2(s, c))
        moved = np.max(np.linalg.norm(_rot2(aw, a_new) + t_new - _rot2(aw, w_ang) - w_t, axis=1))
        w_t, w_ang = t_new, a_new
        if moved <= tol:
            break
        res_w = np.linalg.norm(_rot2(aw, w_ang) + w_t - pw, axis=1)
        w_rob = robust_weights(res_w, np.zeros(len(res_w), int), active=ww > 0, **rkw)
    return w_t, w_ang
