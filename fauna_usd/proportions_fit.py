"""Fit segment proportions to the image at key frames (paper section 3.3).

"First the user must find a correct segment size by adjusting the model to
the image." :func:`fit_proportions` does that adjustment from the contour
points the user placed on the body's edges at frames whose pose is keyed:
it chooses the length and width scales (:mod:`fauna_usd.proportions`) that
put every point on the outline of its segment's projected anatomy.

Geometry (world X right, Y up, Z toward the viewer; orthographic along -Z,
as the tracker): ellipsoid ``e`` with world centre ``c`` and world semi-axis
matrix ``A`` (columns: its axes times its radii) projects to the ellipse
``{x : (x - c)^T M^-1 (x - c) <= 1}``, ``M = A_xy A_xy^T`` (``A_xy``: the X, Y rows).
The residual of a point ``p`` is its signed distance to that outline along
the ray from ``c`` (negative inside), ``|p - c| - rho``, with ``rho`` the
ellipse's radius in that direction; for a segment with several ellipsoids,
the smallest of them (the outline of their union). It is zero exactly on
the outline, so a model of the right proportions at the right pose leaves
no residual. Residuals are in pixels (divided by the plate's units per pixel).

The problem is a bounded, robust nonlinear least squares over one
``(length, width)`` pair per segment that has points or lies on the chain
from the root to one (a parent's scales move its children's joints),
left/right pairs sharing one pair (``symmetric``), solved by
``scipy.optimize.least_squares`` (trust region reflective, ``soft_l1`` loss
of scale ``robust_scale`` pixels, so a few points off the edge do not drag
the fit), with a weak prior ``prior_weight * (scale - 1)`` pixels per scale
that decides what the points leave undetermined. Segments with neither
points nor descendants with points keep their scales.

Points that belong to no particular segment (the outline of a matte, when
the shot has one) take segment :data:`ANY`: their residual is the distance
to the nearest ellipse outline of the whole model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .kinematics import Model, ellipsoid_world, forward_kinematics
from .proportions import check_scales, mirror_pairs, scale_model

#: Segment index of a point on the outline of the whole body (a matte's contour).
ANY = -1
#: Default bounds of a fitted scale (a factor of two either way).
FIT_BOUNDS = (0.5, 2.0)
#: Default robust (soft L1) scale of the residuals, pixels.
ROBUST_SCALE = 2.0
#: Default weight of the prior that pulls an undetermined scale to 1, pixels per unit scale
#: (a 10 % change costs what one point 0.3 px off its edge costs: less than a sharp edge
#: measures, enough to hold the scales the points leave undetermined).
PRIOR_WEIGHT = 3.0


@dataclass
class FitResult:
    """Fitted proportions.

    Attributes
    ----------
    length, width : ndarray, shape (N,)
        Scales per segment (the initial ones where ``fitted`` is False).
    fitted : ndarray of bool, shape (N,)
        Segments whose scales the fit chose.
    rms_before, rms_after : float
        Root mean square residual of the points, pixels, at the initial and
        at the fitted scales.
    points : int
        Number of points used.
    """

    length: np.ndarray
    width: np.ndarray
    fitted: np.ndarray
    rms_before: float
    rms_after: float
    points: int


def outline_distances(
    model: Model,
    root_translation: np.ndarray,
    rotations: np.ndarray,
    points_xy: np.ndarray,
    segments: np.ndarray,
) -> np.ndarray:
    """Signed distance of each point to its segment's projected outline, world units.

    Parameters
    ----------
    model : Model
        At the proportions to test (already scaled).
    root_translation : ndarray, shape (3,)
    rotations : ndarray, shape (N, 4)
        The pose (solver convention).
    points_xy : ndarray, shape (P, 2)
        World X, Y of the points (on the plate plane).
    segments : ndarray of int, shape (P,)
        Segment of each point, or :data:`ANY`.

    Returns
    -------
    ndarray, shape (P,)
        Negative inside the outline; ``inf`` for a point whose segment has no ellipsoid.
    """
    wr, wp = forward_kinematics(model.hierarchy, rotations, root_translation)
    centers, axes = ellipsoid_world(model, wr, wp)
    a = axes * model.anatomy.radii[:, None, :]
    axy = a[:, :2, :]
    minv = np.linalg.inv(axy @ np.swapaxes(axy, 1, 2))  # (E, 2, 2)
    d = points_xy[:, None, :] - centers[None, :, :2]  # (P, E, 2)
    n = np.linalg.norm(d, axis=-1)
    v = np.where(n[..., None] > 1e-12, d / np.maximum(n, 1e-12)[..., None], np.array([1.0, 0.0]))
    rho = 1.0 / np.sqrt(np.einsum("pei,eij,pej->pe", v, minv, v))
    dist = n - rho
    own = (model.anatomy.segments[None, :] == np.asarray(segments)[:, None]) | (
        np.asarray(segments)[:, None] == ANY
    )
    return np.where(own, dist, np.inf).min(axis=1)


def fit_proportions(
    model: Model,
    poses: list,
    points_xy: list,
    segments: list,
    *,
    units_per_pixel: float,
    length=1.0,
    width=1.0,
    fit_width: bool = True,
    symmetric: bool = True,
    bounds: tuple = FIT_BOUNDS,
    robust_scale: float = ROBUST_SCALE,
    prior_weight: float = PRIOR_WEIGHT,
) -> FitResult:
    """Length and width scales that put the points on their segments' outlines.

    Parameters
    ----------
    model : Model
        The unscaled model (its asset's proportions).
    poses : list of tuple
        ``(root_translation (3,), rotations (N, 4))`` per key frame (solver convention).
    points_xy : list of ndarray
        Per key frame, world X, Y of the points ``(P_k, 2)``.
    segments : list of ndarray of int
        Per key frame, the segment of each point ``(P_k,)`` (:data:`ANY` for a
        matte's outline).
    units_per_pixel : float
        The plate's scale (residuals are in pixels).
    length, width : float or array_like (N,)
        Initial scales (the shot's current ones); segments the fit does not
        reach keep them.
    fit_width : bool
        Fit the width scales too (else they stay at ``width``).
    symmetric : bool
        Left/right pairs (:func:`fauna_usd.proportions.mirror_pairs`) share their scales.
    bounds : (float, float)
        Bounds of every fitted scale.
    robust_scale : float
        Soft L1 scale, pixels.
    prior_weight : float
        Pull of every fitted scale toward 1, pixels per unit of scale.

    Returns
    -------
    FitResult
    """
    from scipy.optimize import least_squares

    h = model.hierarchy
    n = len(h)
    length, width = check_scales(length, width, n)
    lo, hi = (float(b) for b in bounds)
    if not 0 < lo < 1 < hi:
        raise InputError(f"fit bounds must satisfy 0 < low < 1 < high, got {bounds}")
    if not (units_per_pixel > 0 and robust_scale > 0 and prior_weight >= 0):
        raise InputError("units_per_pixel and robust_scale must be positive, prior_weight not negative")
    if not (len(poses) == len(points_xy) == len(segments)) or not poses:
        raise InputError("give one pose, one point array and one segment array per key frame")
    pts = [np.asarray(p, float).reshape(-1, 2) for p in points_xy]
    segs = [np.asarray(s, int).reshape(-1) for s in segments]
    total = sum(len(p) for p in pts)
    if total == 0:
        raise InputError("no points to fit the proportions to")
    # segments the fit reaches: those with points and their ancestors (all of them for ANY)
    reach = np.zeros(n, bool)
    for s in np.unique(np.concatenate(segs)):
        if s == ANY:
            reach[:] = True
            continue
        j = int(s)
        while j >= 0:
            reach[j] = True
            j = int(h.parents[j])
    group = np.full(n, -1)
    pairs = mirror_pairs(h.names) if symmetric else {}
    count = 0
    for i in np.flatnonzero(reach):
        j = pairs.get(i)
        if j is not None and group[j] >= 0:
            group[i] = group[j]
        else:
            group[i] = count
            count += 1
    for i, j in pairs.items():  # a pair is fitted when either side is reached
        if group[i] >= 0 and group[j] < 0:
            group[j] = group[i]
    fitted = group >= 0
    per = 2 if fit_width else 1

    def expand(x):
        L, W = length.copy(), width.copy()
        L[fitted] = x[group[fitted] * per]
        if fit_width:
            W[fitted] = x[group[fitted] * per + 1]
        return L, W

    def residuals(x):
        L, W = expand(x)
        m = scale_model(model, L, W)
        out = [
            outline_distances(m, t, r, p, s) / units_per_pixel
            for (t, r), p, s in zip(poses, pts, segs)
            if len(p)
        ]
        r = np.concatenate(out)
        r = np.where(np.isfinite(r), r, 0.0)
        return np.concatenate([r, prior_weight * (x - 1.0)])

    x0 = np.empty(count * per)
    for i in np.flatnonzero(fitted):
        x0[group[i] * per] = length[i]
        if fit_width:
            x0[group[i] * per + 1] = width[i]
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    r0 = residuals(x0)[:total]
    sol = least_squares(
        residuals, x0, bounds=(lo, hi), loss="soft_l1", f_scale=robust_scale, x_scale=0.1, diff_step=1e-4
    )
    L, W = expand(sol.x)
    r1 = residuals(sol.x)[:total]
    return FitResult(
        length=L,
        width=W,
        fitted=fitted,
        rms_before=float(np.sqrt(np.mean(r0**2))),
        rms_after=float(np.sqrt(np.mean(r1**2))),
        points=int(total),
    )
