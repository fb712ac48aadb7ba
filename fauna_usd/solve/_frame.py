"""One frame's solve: the world motion (3.6), then the model (3.5)."""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..anchoring import WORLD
from ..errors import InputError, SolveError
from ..kinematics import Hierarchy, forward_kinematics, to_world
from ._matrices import _rot2
from ._options import KeyPrior, SolveOptions, SolveResult
from ._passes import _solve_model
from ._refine import refine_pose
from ._robust import robust_weights
from ._world import _solve_world


def _as_bool(x, p, name):
    """Per-point flags ``(p,)`` from a bool or an array of shape ``(p,)``."""
    a = np.asarray(x)
    if a.ndim == 0:
        return np.full(p, bool(a))
    if a.shape != (p,):
        raise InputError(f"{name} must be a bool or shape ({p},), got shape {a.shape}")
    return a.astype(bool)


def solve_frame(
    hierarchy: Hierarchy,
    rotations: np.ndarray,
    root_translation: np.ndarray,
    anchor_segments: np.ndarray,
    anchor_local: np.ndarray,
    targets_xy: np.ndarray,
    *,
    translate=True,
    in_plane=True,
    out_of_plane=False,
    weights=None,
    options: SolveOptions | None = None,
    prior: KeyPrior | None = None,
    silhouette=None,
) -> SolveResult:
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
    prior : KeyPrior, optional
        The key-interpolated pose as a prior: each segment that points pull
        is also pulled toward its key rotation under its current parent, the
        root toward its key position, with weights that count as contour
        points (:class:`KeyPrior`). Default: none (the paper's solve). With
        a prior, acceleration "auto" is "anderson" (the Newton step's
        equations have no prior term).
    silhouette : fauna_usd.solve.Silhouette, optional
        The frame's matte (:mod:`fauna_usd.solve._silhouette`): with
        ``options.refine_iterations``, the refinement also fits the projected
        model to it, and turns the segments it constrains that the prior
        holds (tip weight above 0) where no point pulls them. Default None:
        no silhouette term (the passes never use it).

    Returns
    -------
    SolveResult

    Raises
    ------
    InputError
        Shapes that do not match, an anchor segment out of range, a bad
        flag or weight array.
    SolveError
        Non-finite pose, anchors or targets.

    Notes
    -----
    World points first give the world's motion (3.6), which is removed
    from the other targets. Then passes: translation of the root from the
    translate points (3.5.1), then for each segment, root outward (depth
    after depth; segments of one depth never move each other's anchors and
    are updated together), the in-plane rotation (3.5.2) then the
    out-of-plane rotation (3.5.3), clamped to the joint limits; each update
    moves the segment's descendants and their anchors at once. The
    out-of-plane update minimises the paper's error over the segment's side
    of the plate. Between passes the pose may be extrapolated or moved by a
    Newton step (:attr:`SolveOptions.acceleration`); the result is a plain
    pass's. A segment whose longitudinal axis points along world Z has no
    defined out-of-plane axis and is not rotated out of plane. The rotation
    of each segment about its longitudinal axis (twist) stays the initial
    pose's (paper section 5). Departures from the paper's text are listed
    in ``docs/design_notes/solve.md``.
    """
    options = options or SolveOptions()
    n = len(hierarchy)
    q = np.array(rotations, dtype=float)
    tr = np.array(root_translation, dtype=float).reshape(-1)
    if q.shape != (n, 4) or tr.shape != (3,):
        raise InputError(
            f"rotations must be ({n}, 4) and root_translation (3,), got {q.shape} and {tr.shape}"
        )
    seg = np.asarray(anchor_segments).astype(int).reshape(-1)
    p = len(seg)
    loc = np.asarray(anchor_local, dtype=float)
    tgt = np.asarray(targets_xy, dtype=float)
    if loc.shape != (p, 3) or tgt.shape != (p, 2):
        raise InputError(
            f"anchor_local must be ({p}, 3) and targets_xy ({p}, 2) for {p} "
            f"anchor segments, got {loc.shape} and {tgt.shape}"
        )
    if np.any((seg < WORLD) | (seg >= n)):
        raise InputError(
            f"anchor segment {seg[(seg < WORLD) | (seg >= n)][0]} is not a "
            f"segment index in [0, {n}) or WORLD (-1)"
        )
    if not (
        np.all(np.isfinite(loc))
        and np.all(np.isfinite(tgt))
        and np.all(np.isfinite(q))
        and np.all(np.isfinite(tr))
    ):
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
    if prior is not None:
        pq = np.asarray(prior.rotations, dtype=float)
        pt = np.asarray(prior.root_translation, dtype=float).reshape(-1)
        pw = np.broadcast_to(np.asarray(prior.weight, dtype=float), (n,))
        if (
            pq.shape != (n, 4)
            or pt.shape != (3,)
            or not (np.all(np.isfinite(pq)) and np.all(np.isfinite(pt)))
        ):
            raise InputError(
                f"prior rotations must be finite ({n}, 4) and root_translation (3,), "
                f"got {pq.shape} and {pt.shape}"
            )
        prior = (rot.to_matrix(rot.normalize(pq)), pt, pw.copy(), float(prior.translation_weight))
    tol = options.tolerance
    if tol is None:
        tol = 1e-6 * max(float(np.sum(hierarchy.lengths)), 1e-12)
    min_scale = 10.0 * tol if options.robust_min_scale is None else options.robust_min_scale
    rkw = {
        "mode": options.robust,
        "k": options.robust_k,
        "min_scale": min_scale,
        "min_points": options.robust_min_points,
    }

    # --- world (camera) segment, section 3.6 -------------------------------
    world = seg == WORLD
    w_t, w_ang = None, None
    tgt_model = tgt
    if np.any(world):
        aw, pw = loc[world, :2], tgt[world]
        ww = w_user[world]
        use_t, use_r = bool(np.any(f_t[world] & (ww > 0))), bool(np.any(f_in[world] & (ww > 0)))
        w_t, w_ang = _solve_world(
            aw, pw, ww, use_t=use_t, use_r=use_r, max_passes=options.max_passes, tol=tol, rkw=rkw
        )
        tgt_model = _rot2(tgt - w_t, -w_ang)
    world_motion = None if w_t is None else (np.asarray(w_t, float), float(w_ang))

    # --- model, section 3.5 -------------------------------------------------
    model = ~world
    seg_m = np.where(model, seg, 0)
    m = np.flatnonzero(model)
    q, tr, w_model, passes, converged = _solve_model(
        hierarchy,
        q,
        tr,
        seg[m],
        loc[m],
        tgt_model[m],
        f_t[m],
        f_in[m],
        f_out[m],
        w_user[m],
        options,
        tol,
        rkw,
        prior=prior,
    )
    if options.refine_iterations > 0 and len(m):
        q, tr, _ = refine_pose(
            hierarchy,
            q,
            tr,
            seg[m],
            loc[m],
            tgt_model[m],
            w_model,
            prior,
            iterations=options.refine_iterations,
            out_of_plane=bool(np.any(f_out[m] & (w_model > 0))),
            twist=options.refine_twist,
            **({} if silhouette is None else {"silhouette": silhouette, "world": world_motion}),
        )
    w_eff = np.zeros(p)
    w_eff[m] = w_model

    q = np.where(np.sum(q * q_in, axis=1, keepdims=True) < 0, -q, q)
    wr, wp = forward_kinematics(hierarchy, q, tr)
    A = to_world(wr, wp, seg_m, loc)
    residuals = np.linalg.norm(A[:, :2] - tgt_model, axis=1)
    if np.any(world):
        residuals[world] = np.linalg.norm(_rot2(loc[world, :2], w_ang) + w_t - tgt[world], axis=1)
        w_eff = w_eff.copy()
        w_eff[world] = w_user[world] * robust_weights(
            residuals[world], np.zeros(world.sum(), int), active=w_user[world] > 0, **rkw
        )
    return SolveResult(
        rotations=q,
        root_translation=tr,
        residuals=residuals,
        weights=w_eff,
        passes=passes,
        converged=converged,
        world_translation=None if w_t is None else np.asarray(w_t, float),
        world_rotation=w_ang,
    )
