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

**The key's in-plane correction** (``pose_weight > 0``, the default). A key
made by eye is a few pixels and degrees off; with the pose held, the only
way the fit can bring a misplaced segment's outline onto its points is to
widen or stretch it (the dancer's arms, hanging against her body, came out
1.7-1.9 times the model's width: their outer edge, the only edge the matte
shows, was 6 px outside the keyed arm). So the fit also chooses, per key
frame, a bounded in-plane correction of the pose: a shift of the root in the
plate (``shift_bound`` px) and a turn of every reached segment about the
world Z axis at its joint (``turn_bound`` radians; a turn carries the
segment's children). Their prior costs ``pose_weight`` times the
displacement they cause, in pixels: the shift itself, and for a turn the
arc of the farthest point of the segment's subtree (at the key pose): at the
default a turn that moves that point 1 px costs what a point 2 px off its
edge costs.
:attr:`FitResult.poses` holds the corrected poses: the scales fit the image
at those, not at the uncorrected keys (``fauna-usd model --fit`` authors
them into the key at the fit frame).

**Points their segment does not explain.** A snake's segment (its
``fauna:segment``, or its anchors) is a guess where ``snake auto`` chose
it; a point whose own segment's outline is more than ``relabel_px`` pixels
farther from it (at the initial scales and the key pose) than the outline
of the whole model is taken as a point of the body's outline (:data:`ANY`)
instead: it is evidence of the silhouette, not of that segment's size (on
the dancer a snake ``snake auto`` gave to the abdomen lies on her arm's
outer edge, 27 px outside the abdomen and on the arm's outline; held to the
abdomen it made the abdomen twice as wide).

**The matte's interior** (``interior``, optional; ``fauna-usd model --fit``
does not give it): where limbs lie against the body the outline shows no
edge between them, but what the matte holds is body; each interior sample
the model does not cover costs ``fill_weight`` times its distance to the
model's outline (pixels). It recovers a torso hidden behind the arms on a
generated body, but on the dancer it widens the arms again (the gap
between her arms and the model's narrow torso is filled by both). That the model stay inside the matte is what the outline points
already ask (a point inside any ellipse has a negative residual).
Measurements and the history: ``docs/design_notes/proportions.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import rotations as rot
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
#: Default weight of the prior of the key's in-plane correction, per pixel of the displacement
#: it causes: moving the farthest point 1 px costs what one point 2 px off its edge costs, so a
#: correction must buy more than it moves (on shots whose keys are exact, 1 cost 3 mm of the
#: track's error and 2 nothing measurable: docs/design_notes/proportions.md).
POSE_WEIGHT = 2.0
#: Default bound of a segment's in-plane turn, radians (about 11.5 degrees).
TURN_BOUND = 0.2
#: Default bound of the root's shift in the plate, pixels (each of X and Y).
SHIFT_BOUND = 10.0
#: Default distance, pixels, by which a point's own segment's outline may be farther than the
#: whole model's before the point counts as the body's outline (ANY): three robust scales.
RELABEL_PX = 3.0 * ROBUST_SCALE
#: Default weight of a matte interior sample the model does not cover (per pixel of its distance
#: to the model's outline), against 1 for a point of an outline.
FILL_WEIGHT = 1.0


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
    poses : list of tuple
        Per key frame, the corrected pose ``(root_translation (3,), rotations (N, 4))``
        (the given one when the pose is not corrected).
    shifts : ndarray, shape (K, 2)
        Per key frame, the root's shift in the plate, pixels (x right, y up).
    turns : ndarray, shape (K, N)
        Per key frame, each segment's in-plane turn, radians (counter-clockwise in the plate).
    relabeled : int
        Snake points taken as the body's outline (see the module notes).
    """

    length: np.ndarray
    width: np.ndarray
    fitted: np.ndarray
    rms_before: float
    rms_after: float
    points: int
    poses: list
    shifts: np.ndarray
    turns: np.ndarray
    relabeled: int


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
    return _distances(model, wr, wp, points_xy, segments)


def _distances(model: Model, wr: np.ndarray, wp: np.ndarray, points_xy: np.ndarray, segments) -> np.ndarray:
    """:func:`outline_distances` at given world frames ``wr (N, 3, 3)``, ``wp (N, 3)``."""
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


def corrected_frames(hierarchy, rotations, root_translation, turns, shift):
    """World frames of a pose corrected in the plate: each segment turned about world Z at its joint.

    ``turns (N,)`` radians (a segment's turn carries its children), ``shift (2,)``
    world X, Y added to the root. Returns ``(world_rot (N, 3, 3), world_pos (N, 3))``.
    """
    local = rot.to_matrix(np.asarray(rotations, float))
    n = len(hierarchy)
    c, s = np.cos(turns), np.sin(turns)
    rz = np.zeros((n, 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
    wr = np.empty((n, 3, 3))
    wp = np.empty((n, 3))
    wr[0] = rz[0] @ local[0]
    wp[0] = hierarchy.rest_offsets[0] + np.asarray(root_translation, float) + np.r_[shift, 0.0]
    for i in range(1, n):
        p = hierarchy.parents[i]
        wr[i] = rz[i] @ wr[p] @ local[i]
        wp[i] = wp[p] + wr[p] @ hierarchy.rest_offsets[i]
    return wr, wp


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
    pose_weight: float = POSE_WEIGHT,
    turn_bound: float = TURN_BOUND,
    shift_bound: float = SHIFT_BOUND,
    relabel_px: float | None = RELABEL_PX,
    interior: list | None = None,
    fill_weight: float = FILL_WEIGHT,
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
    pose_weight : float
        Prior of the key's in-plane correction, per pixel of displacement; 0 holds the
        poses as given (the fit of the scales alone).
    turn_bound : float
        Largest in-plane turn of a segment, radians.
    shift_bound : float
        Largest shift of the root, pixels (each of X and Y).
    relabel_px : float or None
        See the module notes; None keeps every point's segment.
    interior : list of ndarray or None, optional
        Per key frame, world X, Y ``(Q_k, 2)`` of samples inside the matte (or None):
        each one outside the model costs ``fill_weight`` times its distance to the
        model's outline, pixels (the model should fill the matte).
    fill_weight : float
        Weight of an interior sample's residual.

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
    if not (units_per_pixel > 0 and robust_scale > 0 and prior_weight >= 0 and pose_weight >= 0):
        raise InputError(
            "units_per_pixel and robust_scale must be positive, prior_weight and pose_weight not negative"
        )
    if pose_weight > 0 and not (turn_bound > 0 and shift_bound > 0):
        raise InputError(f"turn_bound and shift_bound must be positive, got {turn_bound}, {shift_bound}")
    if not (len(poses) == len(points_xy) == len(segments)) or not poses:
        raise InputError("give one pose, one point array and one segment array per key frame")
    pts = [np.asarray(p, float).reshape(-1, 2) for p in points_xy]
    segs = [np.asarray(s, int).reshape(-1) for s in segments]
    inner = [np.zeros((0, 2))] * len(poses) if interior is None else interior
    if len(inner) != len(poses) or fill_weight < 0:
        raise InputError("give one interior array (or None) per key frame, and fill_weight not negative")
    inner = [np.zeros((0, 2)) if q is None else np.asarray(q, float).reshape(-1, 2) for q in inner]
    relabeled = 0
    if relabel_px is not None:
        m0 = scale_model(model, length, width)
        for k, ((t, r), p) in enumerate(zip(poses, pts)):
            if not len(p):
                continue
            own = outline_distances(m0, t, r, p, segs[k])
            union = outline_distances(m0, t, r, p, np.full(len(p), ANY))
            far = (segs[k] != ANY) & np.isfinite(own)
            far &= (np.abs(own) - np.abs(union)) / units_per_pixel > relabel_px
            segs[k] = np.where(far, ANY, segs[k])
            relabeled += int(far.sum())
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
    nsc = count * per
    # the key's in-plane correction per key frame: the root's shift (2, px), a turn per reached segment
    turned = np.flatnonzero(reach) if pose_weight > 0 else np.zeros(0, int)
    npose = 2 + len(turned) if pose_weight > 0 else 0
    arc = _turn_arms(model, poses[0], turned, units_per_pixel) if npose else np.zeros(0)

    def expand(x):
        L, W = length.copy(), width.copy()
        L[fitted] = x[group[fitted] * per]
        if fit_width:
            W[fitted] = x[group[fitted] * per + 1]
        return L, W

    def frames(m, k, x):
        t, r = poses[k]
        if not npose:
            return forward_kinematics(m.hierarchy, r, t)
        q = x[nsc + k * npose : nsc + (k + 1) * npose]
        turns = np.zeros(n)
        turns[turned] = q[2:]
        return corrected_frames(m.hierarchy, r, t, turns, q[:2] * units_per_pixel)

    def residuals(x):
        m = scale_model(model, *expand(x[:nsc]))
        out, fill = [], []
        for k, (p, s, q) in enumerate(zip(pts, segs, inner)):
            if not len(p) and not len(q):
                continue
            wr, wp = frames(m, k, x)
            out.append(_distances(m, wr, wp, p, s))
            fill.append(np.maximum(_distances(m, wr, wp, q, np.full(len(q), ANY)), 0.0))
        r = np.concatenate(out) / units_per_pixel
        parts = [np.where(np.isfinite(r), r, 0.0), (fill_weight / units_per_pixel) * np.concatenate(fill)]
        parts.append(prior_weight * (x[:nsc] - 1.0))
        if npose:
            q = x[nsc:].reshape(len(poses), npose)
            parts.append(pose_weight * np.concatenate([q[:, :2], q[:, 2:] * arc], axis=1).ravel())
        return np.concatenate(parts)

    x0 = np.zeros(nsc + npose * len(poses))
    for i in np.flatnonzero(fitted):
        x0[group[i] * per] = length[i]
        if fit_width:
            x0[group[i] * per + 1] = width[i]
    x0[:nsc] = np.clip(x0[:nsc], lo + 1e-9, hi - 1e-9)
    lower, upper = np.full(len(x0), lo), np.full(len(x0), hi)
    x_scale = np.full(len(x0), 0.1)
    if npose:
        b = np.tile(np.r_[[shift_bound] * 2, [turn_bound] * len(turned)], len(poses))
        lower[nsc:], upper[nsc:] = -b, b
        x_scale[nsc:] = np.tile(np.r_[[1.0] * 2, [0.02] * len(turned)], len(poses))  # px, radians
    r0 = residuals(x0)[:total]
    sol = least_squares(
        residuals,
        x0,
        bounds=(lower, upper),
        loss="soft_l1",
        f_scale=robust_scale,
        x_scale=x_scale,
        diff_step=1e-4,
    )
    L, W = expand(sol.x[:nsc])
    r1 = residuals(sol.x)[:total]
    shifts = np.zeros((len(poses), 2))
    turns = np.zeros((len(poses), n))
    if npose:
        q = sol.x[nsc:].reshape(len(poses), npose)
        shifts[:] = q[:, :2]
        turns[:, turned] = q[:, 2:]
    scaled = scale_model(model, L, W).hierarchy
    fixed = [
        _corrected_pose(scaled, pose, turns[k], shifts[k] * units_per_pixel) for k, pose in enumerate(poses)
    ]
    return FitResult(
        length=L,
        width=W,
        fitted=fitted,
        rms_before=float(np.sqrt(np.mean(r0**2))),
        rms_after=float(np.sqrt(np.mean(r1**2))),
        points=int(total),
        poses=fixed,
        shifts=shifts,
        turns=turns,
        relabeled=relabeled,
    )


def _turn_arms(model: Model, pose, turned: np.ndarray, units_per_pixel: float) -> np.ndarray:
    """Pixels a turn of 1 radian moves the farthest point of each ``turned`` segment's subtree.

    Measured in the plate at ``pose`` (the first key frame), at least 1 px.
    """
    h, a = model.hierarchy, model.anatomy
    wr, wp = forward_kinematics(h, pose[1], pose[0])
    centers, _ = ellipsoid_world(model, wr, wp)
    out = np.ones(len(turned))
    for k, i in enumerate(turned):
        sub = np.isin(a.segments, h.descendants(int(i)))
        if sub.any():
            far = np.linalg.norm(centers[sub, :2] - wp[i, :2], axis=1) + a.radii[sub].max(axis=1)
            out[k] = max(far.max() / units_per_pixel, 1.0)
    return out


def _corrected_pose(hierarchy, pose, turns: np.ndarray, shift: np.ndarray) -> tuple:
    """The pose ``(root_translation, rotations)`` whose frames are :func:`corrected_frames`'s.

    A segment's local rotation changes only where it turns itself; its
    quaternion keeps the sign of the given one.
    """
    t, r = (np.asarray(v, float) for v in pose)
    if not np.any(turns) and not np.any(shift):
        return t.copy(), r.copy()
    wr, _ = corrected_frames(hierarchy, r, t, turns, shift)
    q = r.copy()
    for i in np.flatnonzero(turns):
        m = wr[i] if i == 0 else wr[hierarchy.parents[i]].T @ wr[i]
        qi = rot.from_matrix(m)
        q[i] = -qi if np.dot(qi, r[i]) < 0 else qi
    return t + np.r_[shift, 0.0], q
