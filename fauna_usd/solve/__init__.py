"""Automatic repositioning of the model from anchored contour points (paper 3.5, 3.6).

Pure numpy. In a frame, each contour point ``P`` (world units on the plate
plane) pulls on its anchor ``A`` (a fixed position in its segment's frame,
see :mod:`fauna_usd.anchoring`). The solver moves the model with the
paper's closed-form updates, applied from the root outward:

1. translation of the root parallel to the image plane (3.5.1), the mean of
   ``P - A^pw`` over the translate points;
2. for each segment, parents first: an image-plane rotation about world Z
   through the segment origin, the ``r^2``-weighted mean of the angles
   between ``A^pw - O^pw`` and ``P^pw - O^pw`` (3.5.2), carried into the
   segment's frame; then an out-of-plane rotation about the axis
   perpendicular to the segment's longitudinal axis and to world Z that
   minimises the paper's error ``E`` (3.5.3).

Passes repeat until no anchor moves by more than a tolerance. Points
anchored to the world segment (:data:`fauna_usd.anchoring.WORLD`) first
give the world's motion (3.6): a 2D rigid motion of the plate (translation
and rotation about world Z at the plate origin), which is removed from the
other points before the model is solved, so the model's pose is in the
world frame and the world motion is the camera's curve.

Beyond the paper (its section 5 open problems): joint limits clamp each
update (Euler XYZ angles, :func:`fauna_usd.rotations.to_euler_xyz`), and
robust (Tukey or Huber) weights, re-estimated every pass from the
residuals, stop a single wild point from dragging a segment.

Where this implementation departs from the paper's text, and why:

- The root turns about the centroid of the translate anchors, not its
  joint, while it also translates (:attr:`SolveOptions.root_pivot`): the
  same motion, but the paper's pivot converges at a linear rate near 0.9.
- Each segment keeps the longitudinal rotation (twist) of the initial
  pose: after its parent moved, it is re-expressed as its initial local
  rotation swung onto its current axis direction. Without this the twist
  depends on the path of the passes and off-axis anchors never meet.
- The out-of-plane angle is the exact minimiser of the paper's error ``E``
  (a trigonometric polynomial of degree 2 in ``phi``, searched on a grid
  and polished by Newton steps, :func:`_out_of_plane`) over the turns that
  keep the segment on its side of the plate, not the paper's first-order
  ``tan(phi)``. The first-order step, limited so that it cannot cross the
  plate, drove segments whose fit was briefly best near the plate (early
  passes, a parent not yet in place) into it, where ``E`` is even in the
  elevation and the first-order step is zero: they stayed in the plate
  for good. The exact minimum also converges in fewer passes (5 instead
  of 9 on the noise-free recovery problems with "own" influence).
  A segment whose best fit is in the plate stays ``_MIN_TILT`` (1e-5 rad)
  off it on its own side, so the side is still known in the next frame.
- A segment turned out of plane is held on the side of the plate its
  axis started on also against its parents' turns: one that a parent's
  update carried through the plate is mirrored back about the plate (its
  projected axis unchanged) before its own update. Its own update never
  crosses, so without this a chain that overshoots in a pass leaves the
  child in the mirrored depth, a local minimum it cannot leave (recovery
  seed 5 of the tests, built-in influence: the neck, 66 degrees off).
- Passes are accelerated (:attr:`SolveOptions.acceleration`, Anderson
  mixing of the pose parameters over the last passes, safeguarded): the
  paper's passes converge linearly, at rates near 0.95 for chains
  (inverse-kinematic influence) and with robust re-weighting, so a solve
  took 76 passes on average (often the 100 allowed) on the dancer sample.
  Every pass is still the paper's closed-form updates, and a solve ends
  on a plain pass; ``acceleration=None`` gives the plain passes. Where
  points of several segments pull one segment ("chain", "distal"),
  Anderson mixing still needed 14-28 passes a tracked frame; there a
  Newton step on the fixed-point equations after each pass
  (:class:`_NewtonStep`) takes it to about 5.
- Segments of one depth are updated together (they never move each
  other's anchors); the order is still root outward.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import rotations as rot
from ..anchoring import WORLD
from ..errors import InputError, SolveError
from ..kinematics import Hierarchy, forward_kinematics

ROBUST_MODES = (None, "tukey", "huber")
ACCELERATIONS = ("auto", "anderson", "newton", None)
#: Anderson safeguard: the history restarts when a pass's residual (the change it
#: made to the pose parameters, world units) grows over the last pass's.
_SAFEGUARD_GROWTH = 1.0
#: Anderson trust region: an extrapolation moves the pose at most this many
#: times as far as the plain pass it starts from.
_TRUST = 10.0
#: Default cut-off multiples of the robust sigma (95 % Gaussian efficiency).
_DEFAULT_K = {"tukey": 4.685, "huber": 1.345}
#: Median absolute residual to Gaussian sigma.
_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class SolveOptions:
    """Tuning of :func:`solve_frame`.

    Attributes
    ----------
    tolerance : float or None
        Convergence threshold, world units: passes stop when no anchor
        moved by more than this during a pass. None (default): ``1e-6``
        times the model's size (sum of segment lengths), a micrometre for a
        human in metres.
    max_passes : int
        Limit on passes over the hierarchy (default 100).
    robust : {"tukey", "huber", None}
        Robust point weights (default "tukey"). Each pass, the residuals
        ``|P - A^pw|`` of the points anchored to one segment give a scale
        ``sigma = 1.4826 * median`` (segments with fewer than
        ``robust_min_points`` points use the median over all points); a
        point's weight is Tukey's biweight ``(1 - (r/c)^2)^2`` (0 beyond
        ``c``) or Huber's ``min(1, c/r)``, with
        ``c = robust_k * max(sigma, robust_min_scale)``. None: all weights 1.
        The robust weight multiplies the caller's weight.
    robust_k : float or None
        Cut-off in multiples of sigma; None: 4.685 (Tukey) or 1.345 (Huber),
        the usual 95 %-efficiency constants.
    robust_min_scale : float or None
        Floor of sigma, world units, so converged, noise-free points are not
        down-weighted; None: ``10 * tolerance``.
    robust_min_points : int
        Fewest points for a per-segment scale (default 4).
    joint_limits : bool
        Clamp every segment with ``hierarchy.limits_enabled`` to its
        ``limits_min`` / ``limits_max`` (default True).
    root_pivot : {"centroid", "origin"}
        Point about which the root's rotations turn while the root also
        translates. "origin": the root joint, as in the paper; the
        translation and the rotation then undo each other's work and the
        passes converge at the rate ``|mean a|^2 / mean |a|^2`` (``a`` the
        translate anchors relative to the joint), about 0.9 for points along
        a segment starting at its joint. "centroid" (default): the weighted
        centroid of the translate anchors, which decouples the two; this is
        the same rotation about the joint followed by a translation parallel
        to the image plane, so the model's degrees of freedom are unchanged.
        Without translate points the root turns about its joint either way.
    acceleration : {"auto", "anderson", "newton", None}
        How the passes are sped up; every update is still the paper's closed
        form, the solve ends on a plain pass and, when it converges, at a
        fixed point of the passes (where they have several, not always the
        one plain passes reach from the same start).
        "anderson": between passes, the pose is extrapolated from the last
        passes (Anderson acceleration on the root translation and the joint
        rotation vectors); a pass from an extrapolated pose that moves the
        anchors more than the pass before it did is discarded and the solve
        goes on from that earlier pass. "newton": after each pass, a Newton
        step on the equations the passes' fixed point satisfies
        (:class:`_NewtonStep`); a step after which the next pass moves the
        anchors more than the one before is undone and the steps after it
        are shorter; after a second such step, and where no step can be
        solved for, the solve goes on with "anderson"; segments clamped to
        a joint limit are held in the step. "auto" (default):
        "newton" where some segment's influence is "chain" or "distal"
        (points of several segments pull it, so the passes converge slowly:
        distal influence over a tracked sequence took 14-28 passes a frame
        with Anderson, 5 with Newton), "anderson" where every influence is
        "own" (each pass already solves the root-outward system almost
        exactly; Newton steps there cost more than they save).
        None: the paper's plain passes.
    acceleration_memory : int
        Number of previous passes the extrapolation combines (default 5).
    """

    tolerance: float | None = None
    max_passes: int = 100
    robust: str | None = "tukey"
    robust_k: float | None = None
    robust_min_scale: float | None = None
    robust_min_points: int = 4
    joint_limits: bool = True
    root_pivot: str = "centroid"
    acceleration: str | None = "auto"
    acceleration_memory: int = 5

    def __post_init__(self):
        if self.acceleration not in ACCELERATIONS:
            raise InputError(f"acceleration must be one of {ACCELERATIONS}, got "
                             f"{self.acceleration!r}")
        if int(self.acceleration_memory) < 1:
            raise InputError(f"acceleration_memory must be at least 1, got "
                             f"{self.acceleration_memory}")
        if self.root_pivot not in ("centroid", "origin"):
            raise InputError(f"root_pivot must be 'centroid' or 'origin', got {self.root_pivot!r}")
        if self.robust not in ROBUST_MODES:
            raise InputError(f"robust must be one of {ROBUST_MODES}, got {self.robust!r}")
        if self.tolerance is not None and not self.tolerance > 0:
            raise InputError(f"tolerance must be positive (world units), got {self.tolerance}")
        if int(self.max_passes) < 1:
            raise InputError(f"max_passes must be at least 1, got {self.max_passes}")
        if self.robust_k is not None and not self.robust_k > 0:
            raise InputError(f"robust_k must be positive, got {self.robust_k}")


@dataclass
class SolveResult:
    """Output of :func:`solve_frame`.

    Attributes
    ----------
    rotations : ndarray, shape (N, 4)
        Solved joint rotations, quaternions (x, y, z, w), segment in parent.
    root_translation : ndarray, shape (3,)
        Solved root translation (added to the root's rest offset), world units.
    residuals : ndarray, shape (P,)
        Per point, distance on the plate between the target and its
        projected anchor (world anchors moved by the world motion), world
        units; computed for every point, pulling or not.
    weights : ndarray, shape (P,)
        Effective weights of the last pass (caller weight times robust weight).
    passes : int
        Passes over the hierarchy done.
    converged : bool
        Whether the last pass moved no anchor by more than the tolerance.
    world_translation : ndarray, shape (2,) or None
        Motion of the world segment (X, Y world units), None without world points.
    world_rotation : float or None
        Its rotation about world Z at the plate origin, radians. A world
        anchor ``a`` is seen at ``R(world_rotation) a + world_translation``;
        the camera moves by the inverse.
    """

    rotations: np.ndarray
    root_translation: np.ndarray
    residuals: np.ndarray
    weights: np.ndarray
    passes: int
    converged: bool
    world_translation: np.ndarray | None = None
    world_rotation: float | None = None


def robust_weights(residuals: np.ndarray, groups: np.ndarray, *, mode: str | None,
                   k: float | None = None, min_scale: float = 0.0,
                   min_points: int = 4, active: np.ndarray | None = None) -> np.ndarray:
    """Robust weights in [0, 1] of residuals (world units), scale per group.

    See :class:`SolveOptions` for the definition; ``groups`` (P,) are the
    anchor segments. Only ``active`` points (default all; pass the points
    with a positive caller weight) enter the scale estimate, so a hidden
    point cannot change how the visible ones are weighted; inactive points
    get weight 1 (the caller's 0 keeps them out).
    """
    r = np.asarray(residuals, dtype=float)
    if mode is None or len(r) == 0:
        return np.ones_like(r)
    if active is not None:
        active = np.asarray(active, bool)
        out = np.ones_like(r)
        if np.any(active):
            out[active] = robust_weights(r[active], np.asarray(groups)[active], mode=mode, k=k,
                                         min_scale=min_scale, min_points=min_points)
        return out
    k = _DEFAULT_K[mode] if k is None else k
    groups = np.asarray(groups)
    uniq, inv, counts = np.unique(groups, return_inverse=True, return_counts=True)
    med_all = np.median(r)
    # Per-group medians: sort by (group, residual) and pick the middle ones.
    order = np.lexsort((r, inv))
    rs = r[order]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    lo = rs[starts + (counts - 1) // 2]
    hi = rs[starts + counts // 2]
    med = np.where(counts >= min_points, 0.5 * (lo + hi), med_all)
    c = k * np.maximum(_MAD_TO_SIGMA * med, min_scale)[inv]
    c = np.where(c > 0, c, np.inf)
    u = r / c
    if mode == "tukey":
        return np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)
    return np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-300))


def fit_world_motion(anchors_xy: np.ndarray, targets_xy: np.ndarray, weights: np.ndarray, *,
                     rotate: bool = True) -> tuple[np.ndarray, float]:
    """Weighted 2D rigid motion taking world anchors to targets (section 3.6).

    Closed form (weighted Procrustes): the angle about world Z at the plate
    origin and the translation minimising ``sum w |R a + t - p|^2``.

    Returns
    -------
    translation : ndarray, shape (2,)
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


def _rot2(points: np.ndarray, ang: float) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    return np.column_stack([c * points[:, 0] - s * points[:, 1], s * points[:, 0] + c * points[:, 1]])


def _influence_sets(hierarchy: Hierarchy, seg: np.ndarray) -> list:
    """Per segment, the indices of the points that pull on it.

    Influence follows ``hierarchy.influence`` (section 3.5): "own" points
    anchored to the segment; "chain" points anchored to a segment of its
    super-segment (:meth:`Hierarchy.chain_members`) at or below it; "distal"
    points anchored to it or any descendant. A rotation of a segment only
    moves anchors at or below it, so chain members above it never pull it.
    """
    n = len(hierarchy)
    in_desc = np.zeros((n, n), dtype=bool)
    for i in range(n):
        in_desc[i, hierarchy.descendants(i)] = True
    model = seg >= 0
    seg_m = np.where(model, seg, 0)
    infl = []
    for i in range(n):
        below = model & in_desc[i, seg_m]
        mode = hierarchy.influence[i]
        if mode == "own":
            use = model & (seg == i)
        elif mode == "chain":
            chain = np.zeros(n, dtype=bool)
            chain[hierarchy.chain_members(i)] = True
            use = below & chain[seg_m]
        else:  # distal
            use = below
        infl.append(np.flatnonzero(use))
    return infl


def _as_bool(x, p, name):
    a = np.asarray(x)
    if a.ndim == 0:
        return np.full(p, bool(a))
    if a.shape != (p,):
        raise InputError(f"{name} must be a bool or shape ({p},), got shape {a.shape}")
    return a.astype(bool)


def solve_frame(hierarchy: Hierarchy, rotations: np.ndarray, root_translation: np.ndarray,
                anchor_segments: np.ndarray, anchor_local: np.ndarray, targets_xy: np.ndarray,
                *, translate=True, in_plane=True, out_of_plane=False, weights=None,
                options: SolveOptions | None = None) -> SolveResult:
    """Reposition the model so its anchors meet the contour points (3.5, 3.6).

    Parameters
    ----------
    hierarchy : Hierarchy
        Supplies the influence mode per segment and the joint limits.
    rotations : ndarray, shape (N, 4)
        Initial joint rotations (x, y, z, w), e.g. interpolated key poses or
        the previous frame's solution.
    root_translation : ndarray, shape (3,)
        Initial root translation, world units (added to the root's rest
        offset, as in :func:`fauna_usd.kinematics.forward_kinematics`).
    anchor_segments : ndarray of int, shape (P,)
        Anchor segment per point, :data:`fauna_usd.anchoring.WORLD` (-1) for
        the world (camera) segment.
    anchor_local : ndarray, shape (P, 3)
        Anchors in their segment frames (world anchors: world position),
        world units (:func:`fauna_usd.anchoring.make_anchors`).
    targets_xy : ndarray, shape (P, 2)
        Contour points of this frame on the plate, world units (X, Y).
    translate, in_plane, out_of_plane : bool or ndarray of bool, shape (P,)
        Which updates each point drives (its snake's choice, section 3.5):
        root translation, image-plane rotation, out-of-plane rotation.
        For world points, ``translate`` and ``in_plane`` select the world
        motion's translation and rotation.
    weights : ndarray, shape (P,), optional
        Non-negative weights, or a bool visibility mask; points with weight
        0 (occluded, section 3.6) do not pull. Default all 1.
    options : SolveOptions, optional

    Returns
    -------
    SolveResult

    Notes
    -----
    Passes: translation of the root from the translate points, then for
    each segment, root outward (depth after depth; segments of one depth
    never move each other's anchors and are updated together), the
    in-plane rotation then the out-of-plane rotation, clamped to the joint
    limits; each update moves the segment's descendants and their anchors
    at once. The out-of-plane update minimises the paper's error over the
    segment's side of the plate. Between passes the pose is extrapolated
    (:attr:`SolveOptions.acceleration`); the result is a plain pass's. A segment whose
    longitudinal axis points along world Z has no defined out-of-plane axis
    and is not rotated out of plane. Rotations about the longitudinal axis
    are never changed (paper section 5).
    """
    options = options or SolveOptions()
    n = len(hierarchy)
    q = np.array(rotations, dtype=float)
    tr = np.array(root_translation, dtype=float).reshape(-1)
    if q.shape != (n, 4) or tr.shape != (3,):
        raise InputError(f"rotations must be ({n}, 4) and root_translation (3,), got "
                         f"{q.shape} and {tr.shape}")
    seg = np.asarray(anchor_segments).astype(int).reshape(-1)
    p = len(seg)
    loc = np.asarray(anchor_local, dtype=float)
    tgt = np.asarray(targets_xy, dtype=float)
    if loc.shape != (p, 3) or tgt.shape != (p, 2):
        raise InputError(f"anchor_local must be ({p}, 3) and targets_xy ({p}, 2) for {p} "
                         f"anchor segments, got {loc.shape} and {tgt.shape}")
    if np.any((seg < WORLD) | (seg >= n)):
        raise InputError(f"anchor segment {seg[(seg < WORLD) | (seg >= n)][0]} is not a "
                         f"segment index in [0, {n}) or WORLD (-1)")
    if not (np.all(np.isfinite(loc)) and np.all(np.isfinite(tgt)) and np.all(np.isfinite(q))
            and np.all(np.isfinite(tr))):
        raise SolveError("solve_frame received non-finite pose, anchors or targets")
    f_t = _as_bool(translate, p, "translate")
    f_in = _as_bool(in_plane, p, "in_plane")
    f_out = _as_bool(out_of_plane, p, "out_of_plane")
    if weights is None:
        w_user = np.ones(p)
    else:
        w_user = np.asarray(weights, dtype=float).reshape(-1)
        if w_user.shape != (p,) or np.any(w_user < 0) or not np.all(np.isfinite(w_user)):
            raise InputError(f"weights must be finite, non-negative, shape ({p},)")
    q = rot.normalize(q)
    q_in = q.copy()
    tol = options.tolerance
    if tol is None:
        tol = 1e-6 * max(float(np.sum(hierarchy.lengths)), 1e-12)
    min_scale = 10.0 * tol if options.robust_min_scale is None else options.robust_min_scale
    rkw = dict(mode=options.robust, k=options.robust_k, min_scale=min_scale,
               min_points=options.robust_min_points)

    # --- world (camera) segment, section 3.6 -------------------------------
    world = seg == WORLD
    w_t, w_ang = None, None
    tgt_model = tgt
    if np.any(world):
        aw, pw = loc[world, :2], tgt[world]
        ww = w_user[world]
        use_t, use_r = bool(np.any(f_t[world] & (ww > 0))), bool(np.any(f_in[world] & (ww > 0)))
        w_t, w_ang = np.zeros(2), 0.0
        w_rob = np.ones(len(aw))
        for _ in range(int(options.max_passes)):
            t_new, a_new = fit_world_motion(aw, pw, ww * w_rob, rotate=use_r)
            if not use_t:  # rotation only: about the plate origin
                t_new = np.zeros(2)
                if use_r:
                    s = np.sum(ww * w_rob * (aw[:, 0] * pw[:, 1] - aw[:, 1] * pw[:, 0]))
                    c = np.sum(ww * w_rob * np.sum(aw * pw, axis=1))
                    a_new = float(np.arctan2(s, c))
            moved = np.max(np.linalg.norm(_rot2(aw, a_new) + t_new - _rot2(aw, w_ang) - w_t,
                                          axis=1))
            w_t, w_ang = t_new, a_new
            if moved <= tol:
                break
            res_w = np.linalg.norm(_rot2(aw, w_ang) + w_t - pw, axis=1)
            w_rob = robust_weights(res_w, np.zeros(len(res_w), int), active=ww > 0, **rkw)
        tgt_model = _rot2(tgt - w_t, -w_ang)

    # --- model, section 3.5 -------------------------------------------------
    model = ~world
    seg_m = np.where(model, seg, 0)
    m = np.flatnonzero(model)
    q, tr, w_model, passes, converged = _solve_model(
        hierarchy, q, tr, seg[m], loc[m], tgt_model[m], f_t[m], f_in[m], f_out[m], w_user[m],
        options, tol, rkw)
    w_eff = np.zeros(p)
    w_eff[m] = w_model

    q = np.where(np.sum(q * q_in, axis=1, keepdims=True) < 0, -q, q)
    wr, wp = forward_kinematics(hierarchy, q, tr)
    A = np.einsum("pij,pj->pi", wr[seg_m], loc) + wp[seg_m]
    residuals = np.linalg.norm(A[:, :2] - tgt_model, axis=1)
    if np.any(world):
        residuals[world] = np.linalg.norm(_rot2(loc[world, :2], w_ang) + w_t - tgt[world], axis=1)
        w_eff = w_eff.copy()
        w_eff[world] = w_user[world] * robust_weights(residuals[world], np.zeros(world.sum(), int),
                                                      active=w_user[world] > 0, **rkw)
    return SolveResult(rotations=q, root_translation=tr, residuals=residuals, weights=w_eff,
                       passes=passes, converged=converged,
                       world_translation=None if w_t is None else np.asarray(w_t, float),
                       world_rotation=w_ang)


def _rodrigues(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` about unit ``axes (k, 3)`` by ``angles (k,)``."""
    x, y, z = axes[:, 0], axes[:, 1], axes[:, 2]
    c, s = np.cos(angles), np.sin(angles)
    C = 1.0 - c
    m = np.empty((len(angles), 3, 3))
    m[:, 0, 0] = c + x * x * C
    m[:, 0, 1] = x * y * C - z * s
    m[:, 0, 2] = x * z * C + y * s
    m[:, 1, 0] = y * x * C + z * s
    m[:, 1, 1] = c + y * y * C
    m[:, 1, 2] = y * z * C - x * s
    m[:, 2, 0] = z * x * C - y * s
    m[:, 2, 1] = z * y * C + x * s
    m[:, 2, 2] = c + z * z * C
    return m


def _rot_about_xy(nx: np.ndarray, ny: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` about unit axes ``(nx, ny, 0)`` in the plate,
    angles given by their cosines ``c`` and sines ``s`` (Rodrigues with ``z = 0``)."""
    C = 1.0 - c
    nxy = nx * ny * C
    m = np.empty((len(c), 3, 3))
    m[:, 0, 0] = c + nx * nx * C
    m[:, 0, 1] = nxy
    m[:, 0, 2] = ny * s
    m[:, 1, 0] = nxy
    m[:, 1, 1] = c + ny * ny * C
    m[:, 1, 2] = -nx * s
    m[:, 2, 0] = -ny * s
    m[:, 2, 1] = nx * s
    m[:, 2, 2] = c
    return m


def _rot_z_cs(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` about world Z with cosines ``c`` and sines ``s``."""
    m = np.zeros((len(c), 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1], m[:, 2, 2] = c, -s, s, c, 1.0
    return m


def _rotvec_matrices(rv: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` of rotation vectors ``(k, 3)`` (radians)."""
    ang = np.sqrt(np.sum(rv * rv, axis=1))
    axes = rv / np.where(ang > 0, ang, 1.0)[:, None]
    return _rodrigues(axes, ang)


def _matrix_rotvecs(m: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(k, 3)`` (radians) of rotation matrices ``(k, 3, 3)``, angles below pi."""
    v = 0.5 * np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0],
                        m[:, 1, 0] - m[:, 0, 1]], axis=1)  # sin(angle) * axis
    s = np.sqrt(np.sum(v * v, axis=1))
    ang = np.arctan2(s, 0.5 * (m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2] - 1.0))
    return v * np.where(s > 1e-300, ang / np.where(s > 1e-300, s, 1.0), 1.0)[:, None]


def _rot_z(angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    m = np.zeros((len(angles), 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1], m[:, 2, 2] = c, -s, s, c, 1.0
    return m


def _mv(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix times vector, ``(k, 3, 3) @ (k, 3)``."""
    return (m @ v[..., None])[..., 0]


class _GroupedScale:
    """Per-group medians of residuals for the robust scale, index tables built once.

    Same definition as :func:`robust_weights` (``active`` points only, groups of
    fewer than ``min_points`` use the median of all active points), without a
    sort of every point by group on every pass: the residuals are gathered into
    a padded ``(groups, largest group)`` table and sorted along its rows.
    """

    def __init__(self, groups: np.ndarray, active: np.ndarray, min_points: int):
        self.idx = np.flatnonzero(active)
        _, inv, counts = np.unique(groups[self.idx], return_inverse=True, return_counts=True)
        self.inv = inv.reshape(-1)
        order = np.argsort(self.inv, kind="stable")
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        col = np.empty(len(order), dtype=int)
        col[order] = np.arange(len(order)) - starts[self.inv[order]]
        self.table = np.full((len(counts), counts.max() if len(counts) else 0), len(self.idx))
        self.table[self.inv, col] = np.arange(len(self.idx))
        rows = np.arange(len(counts))
        self.lo = (rows, (counts - 1) // 2)
        self.hi = (rows, counts // 2)
        self.small = counts < min_points

    def weights(self, r: np.ndarray, *, mode: str, k: float | None, min_scale: float) -> np.ndarray:
        """Robust weights of residuals ``r (P,)``: 1 for inactive points."""
        out = np.ones(len(r))
        if mode is None or len(self.idx) == 0:
            return out
        ra = r[self.idx]
        vals = np.append(ra, np.inf)[self.table]
        vals.sort(axis=1)
        med = 0.5 * (vals[self.lo] + vals[self.hi])
        if self.small.any():
            med[self.small] = np.median(ra)
        k = _DEFAULT_K[mode] if k is None else k
        c = k * np.maximum(_MAD_TO_SIGMA * med, min_scale)[self.inv]
        u = ra / np.where(c > 0, c, np.inf)
        if mode == "tukey":
            out[self.idx] = np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)
        else:
            out[self.idx] = np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-300))
        return out


class _Level:
    """Index tables of one depth of the hierarchy (siblings never move each other).

    Built once per solve. ``segs`` are the level's segments; ``infl`` /
    ``infl_lab`` the points pulling on them and the level position of the
    segment each pulls; ``moved_*`` the segments and points each level
    segment carries (itself and below, with the level position of the
    carrier); ``in_any`` / ``out_any`` whether any pulling point drives an
    in-plane / out-of-plane update; ``oop`` per segment whether it is turned
    out of plane by any point.
    """

    def __init__(self, h, segs, depth_anc, seg, infl, pull, f_in, f_out, lim_on):
        n = len(h)
        self.segs = segs
        self.k = len(segs)
        pos = np.full(n, -1)
        pos[segs] = np.arange(len(segs))
        anc = depth_anc  # (N,) ancestor of each segment at this depth, -1 if none
        self.moved_segs = np.flatnonzero(anc >= 0)
        self.moved_lab = pos[anc[self.moved_segs]]
        self.moved_pts = np.flatnonzero(anc[seg] >= 0)
        self.moved_pts_lab = pos[anc[seg[self.moved_pts]]]
        ids = [infl[s][pull[infl[s]]] for s in segs]  # weight-0 points never pull
        self.infl = np.concatenate(ids).astype(int) if ids else np.zeros(0, int)
        self.infl_lab = np.concatenate([np.full(len(x), j) for j, x in enumerate(ids)]) \
            if ids else np.zeros(0, int)
        self.f_in = f_in[self.infl].astype(float)
        self.f_out = f_out[self.infl].astype(float)
        self.in_any = bool(np.any(self.f_in > 0))
        self.out_any = bool(np.any(self.f_out > 0))
        self.oop = np.bincount(self.infl_lab, self.f_out, self.k) > 0
        # Per-segment sums over the pulling points as one product: (k, n) indicators.
        self.group = (self.infl_lab[None, :] == np.arange(self.k)[:, None]).astype(float)
        self.parents = h.parents[segs]
        self.is_root = bool(segs[0] == 0)
        self.eyes = np.tile(np.eye(3), (self.k, 1, 1))
        self.axes = h.axes[segs]
        self.offsets = h.rest_offsets[segs]
        self.lim = lim_on[segs]
        self.lim_any = bool(np.any(self.lim))


def _depth_tables(h: Hierarchy) -> tuple[np.ndarray, np.ndarray]:
    """Depth of each segment ``(N,)`` and its ancestor at every depth ``(D, N)`` (-1: none)."""
    n = len(h)
    depth = np.zeros(n, dtype=int)
    for i in range(1, n):
        depth[i] = depth[h.parents[i]] + 1
    anc_at = np.full((depth.max() + 1, n), -1)
    for j in range(n):
        k = j
        while k >= 0:
            anc_at[depth[k], j] = k
            k = h.parents[k]
    return depth, anc_at


class _ModelSolver:
    """The passes of section 3.5 on the model's points (world points excluded).

    State: local rotation matrices ``local (N, 3, 3)``, world frames ``wr, wp``
    and world anchors ``A (P, 3)``, updated in place by every rotation
    (descendants and their anchors follow). The segments of one depth are
    siblings or cousins: no update of one moves the anchors of another, so
    each depth is updated at once (vectorised), depth after depth from the
    root, which is the paper's root-outward order. Everything that does not
    change between passes (levels, influence sets, robust groups) is built
    here once.
    """

    def __init__(self, h, q, tr, seg, loc, tgt, f_t, f_in, f_out, w_user, options, rkw):
        self.h, self.seg, self.loc, self.tgt = h, seg, loc, tgt
        self.w_user, self.options = w_user, options
        self.rkw = {key: v for key, v in rkw.items() if key != "min_points"}
        pull = w_user > 0
        infl = _influence_sets(h, seg)
        depth, anc_at = _depth_tables(h)
        lim_on = h.limits_enabled & bool(options.joint_limits)
        self.levels = [_Level(h, np.flatnonzero(depth == d), anc_at[d], seg, infl, pull,
                              f_in, f_out, lim_on) for d in range(depth.max() + 1)]
        self.idx_t = np.flatnonzero(f_t & pull)
        self.scale = _GroupedScale(seg, pull, options.robust_min_points)
        self.any_out = any(lv.out_any for lv in self.levels)
        # Only out-of-plane turns and joint-limit clamps leave a path-dependent twist.
        self.keep_twist = self.any_out or bool(np.any(lim_on))
        self.local = rot.to_matrix(q)
        self.local_init = self.local.copy()
        for lv in self.levels:
            lv.init = self.local_init[lv.segs]
        self.tr = np.array(tr, dtype=float)
        self.wr = np.empty((len(h), 3, 3))
        self.wp = np.empty((len(h), 3))
        self.frames()
        L0 = _mv(self.wr, h.axes)
        self.side0 = np.sign(L0[:, 2])  # side of the plate each axis points to, initially
        # Scale of each segment's rotation parameters (turn times length: world units).
        self.reach = np.maximum(h.lengths, 0.1 * max(float(np.mean(h.lengths)), 1e-12))
        #: Segments the last pass clamped to a joint limit.
        self.clamped = np.zeros(len(h), dtype=bool)

    # --- state ------------------------------------------------------------------
    def frames(self):
        """World frames and anchors from ``local`` and ``tr`` (forward kinematics by depth)."""
        wr, wp = self.wr, self.wp
        for lv in self.levels:
            if lv.is_root:
                wr[0] = self.local[0]
                wp[0] = self.h.rest_offsets[0] + self.tr
            else:
                P = wr[lv.parents]
                wr[lv.segs] = P @ self.local[lv.segs]
                wp[lv.segs] = wp[lv.parents] + _mv(P, lv.offsets)
        self.A = _mv(wr[self.seg], self.loc) + wp[self.seg]

    def params(self) -> np.ndarray:
        """Pose as one vector: root translation, then per segment the rotation
        vector of its local rotation relative to the initial one times its reach
        (world units throughout, so no parameter dominates the acceleration)."""
        rel = np.swapaxes(self.local_init, 1, 2) @ self.local
        rv = _matrix_rotvecs(rel) * self.reach[:, None]
        return np.concatenate([self.tr, rv.reshape(-1)])

    def refresh(self):
        """Orthonormal local rotations and fresh frames (rounding drift of the passes)."""
        self.local = rot.to_matrix(rot.from_matrix(self.local))
        self.frames()

    def set_params(self, x: np.ndarray):
        self.tr = x[:3].copy()
        rv = x[3:].reshape(-1, 3) / self.reach[:, None]
        self.local = self.local_init @ _rotvec_matrices(rv)
        self.frames()

    # --- one pass -----------------------------------------------------------------
    def weights(self) -> np.ndarray:
        """Caller weight times robust weight, from the current residuals."""
        res = np.sqrt(np.sum((self.A[:, :2] - self.tgt) ** 2, axis=1))
        return self.w_user * self.scale.weights(res, **self.rkw)

    def sweep(self) -> tuple[float, np.ndarray]:
        """One pass: root translation, then each depth root outward.
        Returns the largest anchor displacement (world units) and the weights."""
        A0 = self.A.copy()
        self.clamped[:] = False
        w = self.weights()
        idx_t = self.idx_t
        wt = w[idx_t]
        swt = wt.sum()
        centroid = None
        if swt > 0:  # 3.5.1 translation of the root, parallel to the image plane.
            F = (wt[:, None] * (self.tgt[idx_t] - self.A[idx_t, :2])).sum(0) / swt
            self.tr[:2] += F
            self.wp[:, :2] += F
            self.A[:, :2] += F
            if self.options.root_pivot == "centroid":
                centroid = (wt[:, None] * self.A[idx_t]).sum(0) / swt
        for lv in self.levels:
            self.update_level(lv, w, centroid if lv.is_root else None)
        step = float(np.sqrt(np.max(np.sum((self.A - A0) ** 2, axis=1)))) if len(A0) else 0.0
        return step, w

    def update_level(self, lv, w, centroid):
        """In-plane then out-of-plane update of every segment of one depth (3.5.2, 3.5.3)."""
        segs, k = lv.segs, lv.k
        ids, lab = lv.infl, lv.infl_lab
        R = L = None
        if self.keep_twist:  # the initial twist, and the initial side of the plate
            flip = np.where(lv.oop, self.side0[segs], 0.0) if lv.out_any else None
            R, L = _canonical_frames(lv, self.wr, self.local_init, self.parent_rots(lv), flip)
        elif len(ids) == 0:
            return
        O = self.wp[segs]
        if R is None:
            R = lv.eyes.copy()
            t = np.zeros((k, 3))
            Ai = self.A[ids]
        else:
            t = O - _mv(R, O)
            Ai = _mv(R[lab], self.A[ids]) + t[lab]
        if len(ids):
            ctr = O.copy()
            if centroid is not None:
                ctr[0] = centroid
            if lv.in_any:  # 3.5.2 image-plane rotation about world Z: r^2-weighted mean angle
                th = _in_plane_angles(k, lab, w[ids] * lv.f_in, ctr[lab, :2], Ai, self.tgt[ids])
                Rz = _rot_z(th)
                R = Rz @ R
                t = _mv(Rz, t - ctr) + ctr
                Ai = _mv(Rz[lab], Ai - ctr[lab]) + ctr[lab]
                if L is not None:
                    L = _mv(Rz, L)
            if lv.out_any:  # 3.5.3 out-of-plane rotation about (world Z) x (projected axis)
                phi, axis = _out_of_plane(lv.group, L, ids, lab, w[ids] * lv.f_out, ctr, Ai, self.tgt,
                                          self.side0[segs])
                Rn = _rot_about_xy(axis[:, 0], axis[:, 1], np.cos(phi), np.sin(phi))
                R = Rn @ R
                t = _mv(Rn, t - ctr) + ctr
            if lv.is_root:  # the root's joint keeps its depth (Z is not seen)
                t[0, 2] += O[0, 2] - (R[0] @ O[0] + t[0])[2]
        self.move(lv, R, t)

    def parent_rots(self, lv):
        """World rotations ``(k, 3, 3)`` of the level segments' parents (identity for the root)."""
        if lv.is_root:
            return lv.eyes
        return self.wr[lv.parents]

    def move(self, lv, R, t):
        """Apply the level's world motions ``x -> R x + t`` to each level segment,
        its descendants and their anchors; clamp to the joint limits first."""
        segs, wr, wp = lv.segs, self.wr, self.wp
        Wp = self.parent_rots(lv)
        new_local = np.swapaxes(Wp, 1, 2) @ R @ wr[segs]
        if lv.lim_any:
            R, t = self.clamp(lv, R, t, Wp, new_local)
        self.local[segs] = new_local
        ms, ml = lv.moved_segs, lv.moved_lab
        if lv.is_root:
            self.tr += R[0] @ wp[0] + t[0] - wp[0]
        wr[ms] = R[ml] @ wr[ms]
        wp[ms] = _mv(R[ml], wp[ms]) + t[ml]
        mp, mpl = lv.moved_pts, lv.moved_pts_lab
        self.A[mp] = _mv(R[mpl], self.A[mp]) + t[mpl]

    def clamp(self, lv, R, t, Wp, new_local):
        """Joint limits: clamp ``new_local`` in place (Euler XYZ) and return the
        world motions that realise the clamped rotations (the joint keeps its motion)."""
        h, lim = self.h, lv.lim
        S = lv.segs[lim]
        e = rot.to_euler_xyz(rot.from_matrix(new_local[lim]))
        ec = np.clip(e, h.limits_min[S], h.limits_max[S])
        hit = np.any(e != ec, axis=1)
        if not hit.any():
            return R, t
        self.clamped[S[hit]] = True
        fixed = new_local[lim]
        fixed[hit] = rot.to_matrix(rot.from_euler_xyz(ec[hit]))
        new_local[lim] = fixed
        R, t = R.copy(), t.copy()
        O = self.wp[lv.segs]
        moved_o = _mv(R, O) + t
        R[lim] = Wp[lim] @ new_local[lim] @ np.swapaxes(self.wr[S], 1, 2)
        t[lim] = moved_o[lim] - _mv(R[lim], O[lim])
        return R, t

    def finish(self):
        """Give the returned pose the initial twist too (see :func:`_canonical_frames`)."""
        if not self.keep_twist:
            return
        for lv in self.levels:
            R, _ = _canonical_frames(lv, self.wr, self.local_init, self.parent_rots(lv), None)
            O = self.wp[lv.segs]
            self.move(lv, R, O - _mv(R, O))


class _NewtonStep:
    """Newton steps towards the fixed point of the passes (acceleration "newton").

    The passes stop where every update they make is zero: the mean
    translate-point difference (3.5.1); per segment, the ``r^2``-weighted
    mean in-plane angle over its influence points (3.5.2); and the
    derivative of its out-of-plane error ``E`` (3.5.3, an interior minimum).
    Those are ``D`` equations in the ``D`` quantities the passes move (root
    translation on the plate, a turn about world Z and one about
    Z x (projected axis) per segment that has points for them). A Newton
    step solves their linearisation, Gauss-Newton style: the derivative of
    a point's projected anchor with respect to a turn through joint ``j`` is
    ``e x (A - O_j)`` for the turn's axis ``e`` (the terms proportional to
    the residuals dropped, so the matrix is not symmetric where influence
    sets differ), and the in-plane equation is linearised as its
    least-squares counterpart ``sum w (z x u) . r``, which it equals to
    first order (so the step's limit is still a fixed point of the passes).
    Influence decides which points enter each equation, as in the passes,
    so the system is the passes' for any mix of "own", "chain" and
    "distal". The tables are built once per solve.
    """

    def __init__(self, s: "_ModelSolver"):
        h, seg = s.h, s.seg
        n, p = len(h), len(seg)
        _, anc_at = _depth_tables(h)
        self.anc = np.zeros((p, n), dtype=bool)  # segment j is seg(p) or above it
        for d in range(anc_at.shape[0]):
            a = anc_at[d, seg]
            ok = a >= 0
            self.anc[np.flatnonzero(ok), a[ok]] = True
        drive_in = np.zeros((n, p))
        drive_out = np.zeros((n, p))
        for lv in s.levels:
            np.add.at(drive_in, (lv.segs[lv.infl_lab], lv.infl), lv.f_in)
            np.add.at(drive_out, (lv.segs[lv.infl_lab], lv.infl), lv.f_out)
        self.j_in = np.flatnonzero(drive_in.sum(axis=1) > 0)
        self.j_out = np.flatnonzero(drive_out.sum(axis=1) > 0)
        self.drive_in = drive_in[self.j_in].T      # (P, n_in)
        self.drive_out = drive_out[self.j_out].T   # (P, n_out)
        self.drive_t = np.zeros(p)
        self.drive_t[s.idx_t] = 1.0
        self.n_t = 2 if len(s.idx_t) else 0
        self.dof = self.n_t + len(self.j_in) + len(self.j_out)
        #: Segment of each degree of freedom (-1: the root's translation).
        self.dof_seg = np.concatenate([np.full(self.n_t, -1), self.j_in, self.j_out])

    def pivots(self, s, w):
        """Joint positions ``(N, 3)``, the root's replaced by the passes' pivot."""
        piv = s.wp.copy()
        if s.options.root_pivot == "centroid" and self.n_t:
            wt = w[s.idx_t]
            if wt.sum() > 0:
                piv[0] = (wt[:, None] * s.A[s.idx_t]).sum(0) / wt.sum()
        return piv

    def step(self, s, w) -> np.ndarray | None:
        """The step ``(D,)``: translation, in-plane, out-of-plane turns; None if singular.

        Degrees of freedom that no weighted point drives (an axis along Z,
        every point of a segment weighted 0) and the turns of segments that
        the last pass clamped to a joint limit are left out of the system
        (their step is 0): the limit holds those segments, the others are
        solved with them held."""
        if self.dof == 0:
            return None
        A, tgt = s.A, s.tgt
        piv = self.pivots(s, w)
        r = A[:, :2] - tgt                                   # (P, 2)
        cols, drive = [], []
        if self.n_t:
            cols.append(np.broadcast_to(np.eye(2), (len(A), 2, 2)))
            drive.append(np.repeat(self.drive_t[:, None], 2, axis=1))
        b_in = None
        if len(self.j_in):
            a = A[:, None, :2] - piv[None, self.j_in, :2]     # (P, n_in, 2)
            m = self.anc[:, self.j_in]
            cols.append(np.stack([-a[..., 1] * m, a[..., 0] * m], axis=1))
            drive.append(self.drive_in)
            # the passes' own in-plane equation: sum w r^2 theta (3.5.2)
            v = tgt[:, None, :] - piv[None, self.j_in, :2]
            theta = np.arctan2(a[..., 0] * v[..., 1] - a[..., 1] * v[..., 0],
                               a[..., 0] * v[..., 0] + a[..., 1] * v[..., 1])
            wd = w[:, None] * self.drive_in
            b_in = -(wd * (a[..., 0] ** 2 + a[..., 1] ** 2) * theta).sum(axis=0)
        if len(self.j_out):
            L = _mv(s.wr[self.j_out], s.h.axes[self.j_out])
            lp = np.hypot(L[:, 0], L[:, 1])
            u = L[:, :2] / np.where(lp > 1e-6, lp, 1.0)[:, None]
            az = (A[:, None, 2] - piv[None, self.j_out, 2]) * self.anc[:, self.j_out]
            cols.append(u.T[None, :, :] * az[:, None, :])
            drive.append(self.drive_out * (lp > 1e-6))
        J = np.concatenate(cols, axis=2)                     # (P, 2, D)
        Wd = w[:, None] * np.concatenate(drive, axis=1)      # (P, D)
        Jw = (J * Wd[:, None, :]).reshape(-1, self.dof)
        M = Jw.T @ J.reshape(-1, self.dof)
        b = Jw.T @ r.reshape(-1)
        if b_in is not None:
            b[self.n_t:self.n_t + len(self.j_in)] = b_in
        diag = np.abs(np.diagonal(M))
        act = diag > 1e-12 * max(float(diag.max()), 1e-300)
        seg_of = self.dof_seg
        act &= ~((seg_of >= 0) & s.clamped[np.maximum(seg_of, 0)])
        delta = np.zeros(self.dof)
        if not act.any():
            return None
        try:
            delta[act] = np.linalg.solve(M[np.ix_(act, act)], -b[act])
        except np.linalg.LinAlgError:
            return None
        return delta if np.all(np.isfinite(delta)) else None

    def apply(self, s, w, delta):
        """Move the model by ``delta``: the root's plate translation and, per segment, a
        turn about Z then one about Z x (its projected axis) through its pivot, each
        carried by its ancestors' turns (all from the axes before the step, which the
        linearisation assumes too). Out-of-plane turns keep each axis on its side of
        the plate and off the view direction, as in the passes; the next pass
        applies the joint limits."""
        h = s.h
        n = len(h)
        th = np.zeros(n)
        th[self.j_in] = delta[self.n_t:self.n_t + len(self.j_in)]
        ph = np.zeros(n)
        ph[self.j_out] = delta[self.n_t + len(self.j_in):]
        piv = self.pivots(s, w)
        L = _mv(s.wr, h.axes)
        lp = np.hypot(L[:, 0], L[:, 1])
        e = L[:, :2] / np.where(lp > 1e-6, lp, 1.0)[:, None]
        el = np.arctan2(L[:, 2], lp)
        sgn = np.where(el != 0.0, np.sign(el), s.side0)
        lo = np.where(sgn < 0, el + _MIN_TILT, el - _MAX_TILT)
        hi = np.where(sgn > 0, el - _MIN_TILT, el + _MAX_TILT)
        ph = np.where(lp > 1e-6, np.minimum(np.maximum(ph, lo), hi), 0.0)
        Q = _rot_about_xy(-e[:, 1], e[:, 0], np.cos(ph), np.sin(ph)) @ _rot_z(th)
        C = np.empty_like(Q)  # accumulated turns: C_j = Q_j C_parent
        for lv in s.levels:
            C[lv.segs] = Q[lv.segs] if lv.is_root else Q[lv.segs] @ C[lv.parents]
        # new local rotation: W_p^T C_p^T C_j W_j (the root: C_0 W_0)
        new_world = C @ s.wr
        local = np.empty_like(s.local)
        local[0] = new_world[0]
        par = h.parents[1:]
        local[1:] = np.swapaxes(new_world[par], 1, 2) @ new_world[1:]
        s.local = local
        root = s.wp[0]
        moved = Q[0] @ (root - piv[0]) + piv[0]
        moved[2] = root[2]  # the root's joint keeps its depth, as in the passes
        if self.n_t:
            moved[:2] += delta[:2]
        s.tr = s.tr + (moved - root)
        s.frames()


def _anderson_step(xs: list, fs: list) -> np.ndarray:
    """Anderson (type II) extrapolation from iterates ``xs`` and pass residuals ``fs``.

    ``f = G(x) - x`` with ``G`` one pass; the next iterate combines the last
    passes' results with the weights that best cancel their residuals
    (least squares over the residual differences).
    """
    X, F = np.array(xs), np.array(fs)
    dX, dF = np.diff(X, axis=0), np.diff(F, axis=0)
    gamma = np.linalg.lstsq(dF.T, F[-1], rcond=1e-10)[0]
    return X[-1] + F[-1] - (dX + dF).T @ gamma


def _solve_model(h, q, tr, seg, loc, tgt, f_t, f_in, f_out, w_user, options, tol, rkw):
    """Passes of section 3.5 until no anchor moves by more than ``tol``.

    With ``options.acceleration == "anderson"`` each pass is the paper's pass;
    between passes the pose is extrapolated from the last passes (Anderson
    acceleration, :func:`_anderson_step`), at most ``_TRUST`` times as far as
    the pass moved it. Safeguard: when the pass from an extrapolated pose
    changes the pose more than the pass before it did, the history is dropped
    and the solve goes on from that pass's (plain) result. The converged and
    the returned poses are always the result of a plain pass.
    Returns ``(rotations (N, 4), root_translation, weights, passes, converged)``.
    """
    if not np.any(w_user > 0):
        return q, np.array(tr, float), np.zeros(len(seg)), 0, True
    s = _ModelSolver(h, q, tr, seg, loc, tgt, f_t, f_in, f_out, w_user, options, rkw)
    mode = options.acceleration
    if mode == "auto":
        mode = "anderson" if all(i == "own" for i in h.influence) else "newton"
    if mode == "newton":
        return _solve_newton(s, _NewtonStep(s), options, tol)
    return _solve_passes(s, options, tol, accel=mode == "anderson")


def _solve_passes(s: "_ModelSolver", options, tol, *, accel: bool, passes: int = 0, w=None):
    """Plain or Anderson-accelerated passes (see :func:`_solve_model`) from the
    solver's current state, ``passes`` of ``options.max_passes`` already spent."""
    memory = int(options.acceleration_memory)
    xs, fs = [], []
    converged = False
    last_merit = np.inf
    w = s.w_user if w is None else w
    x = s.params() if accel else None
    while passes < int(options.max_passes):
        step, w = s.sweep()
        passes += 1
        if step <= tol:
            converged = True
            break
        if not accel or passes >= int(options.max_passes):
            if passes % 8 == 0:
                s.refresh()
            continue
        g = s.params()
        f = g - x
        merit = float(np.linalg.norm(f))
        if xs and merit > _SAFEGUARD_GROWTH * last_merit:
            xs, fs = [], []  # the extrapolation did not help: restart from this plain pass
        xs.append(x)
        fs.append(f)
        del xs[:-(memory + 1)], fs[:-(memory + 1)]
        last_merit = merit
        x = g  # the next pass starts from this pass's result ...
        if len(xs) > 1:  # ... or from the extrapolation
            xa = _anderson_step(xs, fs)
            d = xa - g
            nd = float(np.linalg.norm(d))
            if nd > _TRUST * merit:  # no longer jump than TRUST plain passes
                xa = g + d * (_TRUST * merit / nd)
            s.set_params(xa)
            x = xa
        elif passes % 8 == 0:
            s.refresh()
    s.finish()
    return rot.normalize(rot.from_matrix(s.local)), s.tr, w, passes, converged


#: Largest turn (radians) of one Newton step; a longer step is scaled down.
_NEWTON_MAX_TURN = 0.3
#: Factor on that limit after the first step that had to be undone.
_NEWTON_SHRINK = 0.25


def _solve_newton(s: "_ModelSolver", newton: _NewtonStep, options, tol):
    """Passes with a Newton step (:class:`_NewtonStep`) after each one.

    Safeguard: when the pass after a Newton step moves the anchors more
    than the pass before it did, the step is undone (the pose goes back to
    that earlier pass's result, clamp flags included). After the first such
    step the next may turn at most ``_NEWTON_SHRINK`` times as far as it did;
    after the second, and where no step can be solved for (every degree of
    freedom held or undriven, a singular system), the solve goes on with
    Anderson-accelerated passes. (Shrinking on and on cost passes: on the
    benchmark's tracked sequence with the built-in influences, up to 83 a
    frame, against 63 with this rule and 21 with Anderson at the first undo,
    which in turn left twice as many large-motion problems unconverged.)
    The converged and returned poses are the result of a plain pass, as
    with Anderson acceleration.
    """
    passes, converged = 0, False
    w = s.w_user
    limit, undone = _NEWTON_MAX_TURN, 0
    before = None  # the state a Newton step started from, and its largest turn
    while passes < int(options.max_passes):
        step, w = s.sweep()
        passes += 1
        if step <= tol:
            converged = True
            break
        if before is not None and step > before[2]:
            # undo the step: the pass before it is known, so go on from its result
            s.local, s.tr, step, w, clamped, turned = before
            s.clamped[:] = clamped
            s.frames()
            limit = _NEWTON_SHRINK * turned
            undone += 1
        before = None
        if passes >= int(options.max_passes):
            break
        delta = newton.step(s, w) if undone < 2 else None
        if delta is None:
            return _solve_passes(s, options, tol, accel=True, passes=passes, w=w)
        turns = np.abs(delta[newton.n_t:])
        big = float(turns.max()) if len(turns) else 0.0
        if big > limit:
            delta = delta * (limit / big)
        if passes % 8 == 0:
            s.refresh()
        before = (s.local.copy(), s.tr.copy(), step, w, s.clamped.copy(), min(big, limit))
        newton.apply(s, w, delta)
    s.finish()
    return rot.normalize(rot.from_matrix(s.local)), s.tr, w, passes, converged


#: Smallest tilt (radians) an out-of-plane update leaves a segment with: a segment
#: whose best fit lies in the plate stays this close to it on its own side, so
#: the side is still known in the next frame. 1e-9 did not survive the end of a
#: solve (quaternion round trip, float32 on the stage): a hand left in the plate
#: came out at -5e-6 degrees, on the other side, and stayed there in the frames after.
_MIN_TILT = 1e-5


def _out_of_plane(group, L, ids, lab, wo, ctr, A_ids, tgt, side):
    """Angles ``phi (k,)`` and world axes ``(k, 3)`` of the out-of-plane turns (3.5.3).

    In the frame turned by alpha about Z that lays the projected axis on X,
    the turn is about Y by ``phi`` and the error of a point is its X
    difference: the paper's ``E = sum (P_x - A_x cos phi - A_z sin phi)^2``
    (weighted). ``E`` is a trigonometric polynomial of degree 2 in ``phi``;
    its minimum is found over the turns that keep the axis on its side of the
    plate, elevation ``el - phi`` between ``_MIN_TILT`` and ``_MAX_TILT``
    (90 degrees less ``_MIN_TILT``) on the side of ``el`` (``side`` where
    ``el`` is 0; both sides where ``side`` is 0), on a grid (and no turn)
    polished by Newton steps; it never increases ``E``. The paper takes the first-order solution
    ``tan phi = sum A_z (P_x - A_x) / sum (A_x (P_x - A_x) + A_z^2)`` instead.
    ``group (k, n)`` holds 1 where point ``j`` pulls segment ``i`` (``lab``).
    """
    lp = np.hypot(L[:, 0], L[:, 1])
    okax = lp > 1e-6
    inv = 1.0 / np.where(okax, lp, 1.0)
    ex, ey = L[:, 0] * inv, L[:, 1] * inv
    c = ctr[lab]
    exl, eyl = ex[lab], ey[lab]
    a = A_ids - c
    ax = a[:, 0] * exl + a[:, 1] * eyl
    az = a[:, 2]
    pt = tgt[ids]
    wpx = wo * ((pt[:, 0] - c[:, 0]) * exl + (pt[:, 1] - c[:, 1]) * eyl)
    wax, waz = wo * ax, wo * az
    # E(phi) - const = k . (cos phi, cos 2phi, sin phi, sin 2phi), coefficients k (k, 4)
    sums = group @ np.stack([wpx * ax, wax * ax - waz * az, wpx * az, wax * az, wo], axis=1)
    coef = sums[:, :4] * _OOP_COEF
    el = np.arctan2(L[:, 2], lp)
    sgn = np.where(el != 0.0, np.sign(el), side)
    lo = np.where(sgn < 0, el + _MIN_TILT, el - _MAX_TILT)
    hi = np.where(sgn > 0, el - _MIN_TILT, el + _MAX_TILT)
    grid = lo[:, None] + (hi - lo)[:, None] * _OOP_STEPS
    grid[:, 0] = np.minimum(np.maximum(0.0, lo), hi)  # no turn: where passes end
    phi = grid[np.arange(len(lo)), np.argmin(_trig_basis(grid) @ coef[:, :, None], axis=1)[:, 0]]
    # first and second derivatives of E as coefficients of the same basis
    dk = np.stack([coef @ _OOP_D1, coef @ _OOP_D2], axis=1)  # (k, 2, 4)
    for _ in range(2):  # Newton polish of the best grid point
        d = dk @ _trig_basis(phi[:, None])[:, 0, :, None]
        d1, d2 = d[:, 0, 0], d[:, 1, 0]
        step = np.where(d2 > 0, d1 / np.where(d2 > 0, d2, 1.0), 0.0)
        phi = np.minimum(np.maximum(phi - step, lo), hi)
    worse = (_trig_basis(phi[:, None])[:, 0] * coef).sum(axis=1) >= coef[:, 0] + coef[:, 1]
    phi = np.where(okax & ~worse & (sums[:, 4] > 0), phi, 0.0)
    axis = np.zeros((len(lo), 3))
    axis[:, 0], axis[:, 1] = -ey, ex
    return phi, axis


#: Factors turning the grouped sums (px ax, ax^2 - az^2, px az, ax az) into the
#: coefficients of cos phi, cos 2phi, sin phi, sin 2phi in ``E`` (3.5.3).
_OOP_COEF = np.array([-2.0, 0.5, -2.0, 1.0])
#: ``coef @ _OOP_D1`` / ``_OOP_D2``: the first / second derivative of ``E`` in the same basis.
_OOP_D1 = np.array([[0, 0, -1, 0], [0, 0, 0, -2], [1, 0, 0, 0], [0, 2, 0, 0]], float)
_OOP_D2 = np.array([[-1, 0, 0, 0], [0, -4, 0, 0], [0, 0, -1, 0], [0, 0, 0, -4]], float)
#: Largest elevation (radians, either side) an update leaves an axis at: at least
#: ``_MIN_TILT`` off Z, where it would have no projected direction to turn about.
_MAX_TILT = 0.5 * np.pi - _MIN_TILT
#: Grid of the out-of-plane search over a quarter turn (then Newton polish), as
#: fractions of it: 17 points 5.6 degrees apart (``E`` has at most two minima a
#: turn) after a first column that :func:`_out_of_plane` sets to "no turn".
_OOP_STEPS = np.concatenate([[0.0], np.linspace(0.0, 1.0, 17)])


def _trig_basis(phi: np.ndarray) -> np.ndarray:
    """``(cos phi, cos 2phi, sin phi, sin 2phi)`` of angles ``(k, m)`` as ``(k, m, 4)``."""
    a = phi[..., None] * _ONE_TWO
    return np.concatenate([np.cos(a), np.sin(a)], axis=-1)


_ONE_TWO = np.array([1.0, 2.0])


def _in_plane_angles(k, lab, wi, c, Ai, tgt):
    """Per level segment, the ``r^2``-weighted mean angle (radians) from the
    projected anchors ``Ai`` to the targets about the centres ``c`` (3.5.2)."""
    u = Ai[:, :2] - c
    v = tgt - c
    theta = np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1])
    r2 = wi * (u[:, 0] ** 2 + u[:, 1] ** 2)
    den = np.bincount(lab, r2, k)
    return np.divide(np.bincount(lab, r2 * theta, k), den, out=np.zeros(k), where=den > 0)


def _canonical_frames(lv, wr, local_init, parent_rot, flip):
    """World motions giving a level's segments their canonical frames, and their axes.

    Twist: the solver never turns a segment about its own axis on purpose
    (paper section 5: the keyed twist remains), but turns about Z and about
    out-of-plane axes, interleaved with the parent's, leave a path-dependent
    twist. The segment's frame is reset to its initial local rotation
    carried by the current parent, swung onto the current axis direction by
    a turn about Z then about (Z x projected axis): the axis does not move.

    Side: where ``flip (k,)`` is given, it holds per segment the side of the
    plate (+1, -1, 0 for none) its axis must point to; an axis found on the
    other side (a parent's turn carried it through the plate; the segment's
    own update never crosses) is mirrored about the plate, which keeps its
    projection (the orthographic depth ambiguity, 3.5.3).

    Returns ``(R (k, 3, 3), axes (k, 3))``: world rotations about the joints
    taking the current frames to the canonical ones (identity where an axis
    points along Z), and the world longitudinal axes after them.
    """
    base = parent_rot @ lv.init
    cur = wr[lv.segs]
    lf = _mv(base, lv.axes)
    lt = _mv(cur, lv.axes)
    hf, ht = np.hypot(lf[:, 0], lf[:, 1]), np.hypot(lt[:, 0], lt[:, 1])
    ok = (hf > 1e-9) & (ht > 1e-9)
    if flip is not None:
        mirror = ok & (lt[:, 2] * flip < 0)
        if mirror.any():
            lt = lt.copy()
            lt[mirror, 2] *= -1.0
    # Turn about Z taking the projected axis direction uf to ut, then about
    # Z x ut by the difference of elevations (cosines and sines from the unit axes).
    hf_, ht_ = np.where(ok, hf, 1.0), np.where(ok, ht, 1.0)
    ufx, ufy = lf[:, 0] / hf_, lf[:, 1] / hf_
    utx, uty = lt[:, 0] / ht_, lt[:, 1] / ht_
    cz, sz = ufx * utx + ufy * uty, ufx * uty - ufy * utx
    cp, sp = hf * ht + lf[:, 2] * lt[:, 2], lf[:, 2] * ht - hf * lt[:, 2]
    n = np.hypot(cp, sp)  # 1 up to the rounding drift of the axes
    n = np.where(n > 0, n, 1.0)
    cp, sp = cp / n, sp / n
    D = _rot_about_xy(-uty, utx, cp, sp) @ _rot_z_cs(cz, sz)
    R = D @ base @ np.swapaxes(cur, 1, 2)
    if not ok.all():
        R[~ok] = np.eye(3)
    return R, np.where(ok[:, None], lt, _mv(cur, lv.axes))
