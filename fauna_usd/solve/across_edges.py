"""One frame's pose from its anchored snakes, optionally fitted across the snakes' edges.

Pure numpy, on :func:`fauna_usd.solve.solve_frame` (paper section 3.5). The
snakes of a frame are given per name; contour points are image pixels (x
right, y down, origin at the top-left corner of the top-left pixel), anchors
and poses world units (X right, Y up, Z toward the viewer).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .. import rotations as rot
from ..contours.carry import anchor_world
from ..contours.params import polyline_normals
from ..kinematics import forward_kinematics
from ..results import WorldMotion
from ._frame import solve_frame
from ._model import _influence_sets
from ._options import KeyPrior, SolveOptions

if TYPE_CHECKING:
    from ..kinematics import Hierarchy
    from ..prediction import Pins
    from ..projection import ImagePlane

__all__ = ["AcrossEdgeOptions", "FrameSolve", "key_turn_from_evidence", "solve_snakes"]


@dataclass(frozen=True)
class AcrossEdgeOptions:
    """How contour points pull their anchors.

    Attributes
    ----------
    enabled : bool
        Across-edge fitting: a point pulls its anchor across its snake (along
        the snake's normal there) fully and along it with ``tangent_weight``.
        False (default): the paper's full point-to-anchor pull.
    iterations : int
        Largest number of re-projections of the across-edge targets.
    tolerance : float
        Re-projection stops when no anchor moved by more than this, pixels.
    tangent_weight : float
        Weight (0..1) of the along-snake part of a point's pull: 0 is pure
        point-to-line, 1 the full pull.
    """

    enabled: bool = False
    iterations: int = 10
    tolerance: float = 0.01
    tangent_weight: float = 0.0


@dataclass
class FrameSolve:
    """The solved pose of one frame and how well it fits.

    Attributes
    ----------
    root_translation : ndarray, shape (3,)
        Relative to the root's rest offset, world units.
    rotations : ndarray, shape (N, 4)
        Local joint rotations, quaternions (x, y, z, w).
    residuals : dict of str to ndarray, shape (K,)
        Per snake, each point's distance from its anchor at the solved pose,
        pixels (across the snake when fitted across edges; world points:
        from their anchor moved by the world motion).
    world : WorldMotion or None
        The world segment's motion, where world-anchored points were solved.
    prior_weights : ndarray, shape (N,), or None
        The key prior's tip weight per segment that the solve used (with
        ``prior_turn``: the weights the points' measured misfit gave), in
        contour points; None without a prior.
    evidence : ndarray, shape (N,), or None
        With ``prior_turn``: per segment, the sum of its points' robust
        weights in the solve without the prior (``n``; a segment with no
        points of its own that the solve turns: of the points that pull it);
        else None.
    misfit2 : ndarray, shape (N,), or None
        With ``prior_turn``: per segment, its points' mean squared misfit
        in that solve (``s^2``, at least the frame's pooled misfit and
        ``misfit_floor`` squared), plate units squared; else None.
    key_turn2 : ndarray, shape (N,), or None
        With ``prior_turn``: per segment, the key's expected squared turn
        error the weights used, radians squared (``prior_turn`` squared, or
        more with ``prior_from_evidence``); else None.
    """

    root_translation: np.ndarray
    rotations: np.ndarray
    residuals: dict
    world: WorldMotion | None = None
    prior_weights: np.ndarray | None = None
    evidence: np.ndarray | None = None
    misfit2: np.ndarray | None = None
    key_turn2: np.ndarray | None = None


def key_turn_from_evidence(
    hierarchy: Hierarchy,
    pose: tuple,
    key_rotations: np.ndarray,
    pulled: np.ndarray,
    misfit2: np.ndarray,
    evidence: np.ndarray,
) -> float:
    """The key pose's squared turn error that a frame's evidence shows, radians squared.

    For each segment its own points pull, its tip in ``pose`` (solved from
    the points without the keys) is compared with its tip turned to the
    key's local rotation under the same parent: the squared distance on the
    plate, less what the points' own error explains (their mean squared
    misfit over their count, ``misfit2 / evidence``), over the segment's
    squared length, estimates the key's squared turn error there (an
    empirical-Bayes estimate of the prior's variance). The mean over the
    segments pools the frame's evidence, with the largest estimate left out
    where there are three or more: one segment's points alone (a snake that
    drifted off its edge) do not make the keys count for less everywhere.

    Parameters
    ----------
    hierarchy : fauna_usd.kinematics.Hierarchy
    pose : tuple (root_translation (3,), rotations (N, 4))
        The pose solved without the prior, world units and quaternions (x, y, z, w).
    key_rotations : ndarray, shape (N, 4)
        The key-interpolated local rotations.
    pulled : ndarray of bool, shape (N,)
        Segments with points of their own that pull.
    misfit2, evidence : ndarray, shape (N,)
        Per segment its points' mean squared misfit (plate units squared) and
        the sum of their weights.

    Returns
    -------
    float
        The pooled estimate (below 0 where the points' error explains more
        than the distance); 0 with no pulled segment of non-zero length.
    """
    h = hierarchy
    own = np.asarray(pulled, bool) & (h.lengths > 1e-12)
    if not np.any(own):
        return 0.0
    wr, wp = forward_kinematics(h, np.asarray(pose[1], float), np.asarray(pose[0], float))
    bone = h.axes * h.lengths[:, None]
    par = h.parents
    parent_rot = np.where((par >= 0)[:, None, None], wr[np.maximum(par, 0)], np.eye(3))
    key = rot.to_matrix(rot.normalize(np.asarray(key_rotations, float)))
    tip = np.einsum("nab,nb->na", wr, bone)
    key_tip = np.einsum("nab,nbc,nc->na", parent_rot, key, bone)
    d2 = np.sum((tip - key_tip)[own, :2] ** 2, axis=1)
    noise = np.asarray(misfit2, float)[own] / np.maximum(np.asarray(evidence, float)[own], 1e-300)
    est = np.sort((d2 - noise) / h.lengths[own] ** 2)
    return float(np.mean(est[:-1] if len(est) >= 3 else est))


def solve_snakes(
    hierarchy: Hierarchy,
    pose: tuple,
    anchors: dict,
    points: dict,
    visible: dict,
    freedoms: dict,
    plane: ImagePlane,
    *,
    plate_depth: float,
    across: AcrossEdgeOptions = AcrossEdgeOptions(),
    solve_options: SolveOptions | None = None,
    pins: Pins | None = None,
    solver: Callable | None = None,
    prior: KeyPrior | None = None,
    prior_turn: float | None = None,
    misfit_floor: float = 0.0,
    prior_from_evidence: bool = False,
    start_from_prior: bool = False,
    silhouette=None,
) -> FrameSolve:
    """Solve a frame's pose from its anchored snakes (paper section 3.5).

    With ``across.enabled`` a point that slid along a smooth edge says where
    the edge is, much less where along it the anchor sits (the aperture
    problem of the paper's section 5): the closed-form solve runs on targets
    ``A + d_n + w (d - d_n)`` with ``d = P - A``, ``d_n`` its part along the
    snake's normal at ``P`` and ``w = across.tangent_weight``, re-projected as
    the anchors move; the fixed point is a weighted point-to-line plus
    point-to-point fit. World-segment points pull fully.

    Parameters
    ----------
    hierarchy : fauna_usd.kinematics.Hierarchy
    pose : tuple (root_translation (3,), rotations (N, 4))
        Initial pose (the prediction), world units and quaternions (x, y, z, w).
    anchors : dict of str to tuple (segments (K,) int, local (K, 3))
        Each snake's anchors (:func:`fauna_usd.contours.carry.anchor_world`);
        the snakes solved, in this order.
    points : dict of str to ndarray, shape (K, 2)
        Each snake's contour points this frame, pixels.
    visible : dict of str to ndarray of bool, shape (K,)
        Which points pull (hidden anchors do not, section 3.6).
    freedoms : dict of str to tuple (translate, in_plane, out_of_plane) of bool
        Which updates each snake's points drive (its ``fauna:translate``,
        ``fauna:inPlane``, ``fauna:outOfPlane``).
    plane : fauna_usd.projection.ImagePlane
    plate_depth : float
        World Z of the plate (world-segment anchors).
    across : AcrossEdgeOptions
    solve_options : fauna_usd.solve.SolveOptions, optional
        In world units.
    pins : fauna_usd.prediction.Pins, optional
        What is keyed at this frame: those segments (and root translation)
        end at their keys, whatever the solve found.
    solver : callable, optional
        Replaces :func:`fauna_usd.solve.solve_frame` (same signature and result).
    prior : fauna_usd.solve.KeyPrior, optional
        The key-interpolated pose as a prior of every solve (passed to the
        solver only when given).
    prior_turn : float, optional
        With ``prior``: weigh the keys against the points by their expected
        errors (inverse variances) instead of ``prior.weight``. The points'
        error is measured: a first solve without the prior, then per segment
        the RMS distance ``s`` of its own points from their anchors (across
        the snake with across-edge fitting; robust weights applied; plate
        units), over ``n``, the sum of those
        weights. The key's expected error at the tip is ``L * prior_turn``
        (``L`` the segment's length, ``prior_turn`` radians). Each segment's
        tip weight is then ``prior.weight * n (s / (L prior_turn))^2``: the keys count as
        much as the snake's points where the points disagree with each
        other (with any pose of the segment) by as much as the key is
        expected to be off, and little where they fit tightly. The second
        solve starts from the first's pose. A segment with no points of its
        own that points of other segments pull (its influence set,
        ``hierarchy.influence``: chain or distal) gets ``n`` and ``s`` of
        those points, so the refinement (``solve_options.refine_iterations``),
        which turns it, holds it too (it had no prior before).
    misfit_floor : float
        With ``prior_turn``: the smallest ``s``, pixels (default 0). Also,
        ``s`` is never below the frame's pooled misfit (the weighted RMS
        misfit of all its body points in the first solve): a segment's own
        misfit understates its points' error, since the fit absorbs part
        of it (a snake of five points fits its segment's turns closely, one
        point with an in-plane turn fits exactly) and points that slide
        along their contour together show none; the frame's points as a
        whole say how well this frame's contours fit any pose.
    prior_from_evidence : bool
        With ``prior_turn``: the key's expected turn error in this frame is
        also at least what the first solve shows of it
        (:func:`key_turn_from_evidence`): where the frame's points
        together put the body far from the keys (a pose held long after
        its only key, keys that are a poor guess), the keys count for less
        in every segment with points of its own. ``prior_turn`` stays the
        least expected error, and the error of segments that only other
        segments' points (their chain) or the matte turn. Default False.
    start_from_prior : bool
        With ``prior``: the solve starts from the prior's joint rotations
        below the root (the root's rotation and translation from ``pose``)
        instead of ``pose``'s, so a segment that nothing turns keeps its key
        (not the prediction's drift) and the passes' local fixed point is
        the one nearest the keys. Default False.
    silhouette : fauna_usd.solve.Silhouette, optional
        The frame's matte, for the refinement (passed to the solver only
        when given; :func:`fauna_usd.solve.solve_frame`). With ``prior_turn``,
        a segment no point pulls but the matte's outline shows gets the tip
        weight ``prior.weight * m (sigma / (L prior_turn))^2``: ``m`` its
        outline samples times the silhouette's weight, ``sigma`` the
        silhouette's Huber scale (the matte's expected error), as a snake's
        points would with that misfit.

    Returns
    -------
    FrameSolve
        The initial pose unchanged, no residuals, when no snake is anchored.
    """
    if not anchors:
        return FrameSolve(pose[0], pose[1], {}, None)
    h = hierarchy
    names = list(anchors)
    segs = np.concatenate([anchors[n][0] for n in names])
    local = np.concatenate([anchors[n][1] for n in names])
    # (one conversion of all the points: it is elementwise)
    targets = plane.pixels_to_world(
        np.concatenate([np.asarray(points[n], float).reshape(-1, 2) for n in names])
    )
    targets = np.ascontiguousarray(targets[:, :2])
    sizes = [len(anchors[n][0]) for n in names]
    flags = {
        k: np.repeat(np.array([freedoms[n][j] for n in names]), sizes)
        for j, k in enumerate(("translate", "in_plane", "out_of_plane"))
    }
    weights = np.concatenate([visible[n] for n in names]).astype(float)
    body = segs >= 0
    fit_across = across.enabled and np.any(body)
    if fit_across:
        normals = np.concatenate([polyline_normals(points[n]) for n in names])
        normals[:, 1] *= -1.0  # image y down -> world Y up

    def anchors_xy(r, t):
        wr, wp = forward_kinematics(h, r, t)
        return anchor_world(wr, wp, segs, local, plate_depth=plate_depth)[:, :2]

    def run(r, t, goal, options=solve_options, **extra):
        """One closed-form solve of the frame's points toward ``goal`` from pose ``(t, r)``."""
        return (solver or solve_frame)(
            h,
            r,
            t,
            segs,
            local,
            goal,
            translate=flags["translate"],
            in_plane=flags["in_plane"],
            out_of_plane=flags["out_of_plane"],
            weights=weights,
            options=options,
            **extra,
            **sil,
        )

    t, r = pose
    if start_from_prior and prior is not None:
        r = np.array(r, dtype=float)
        r[1:] = np.asarray(prior.rotations, float)[1:]
    goal = targets
    extra = {} if prior is None else {"prior": prior}
    sil = {} if silhouette is None else {"silhouette": silhouette}
    n_s = var = turn2 = None
    if prior is not None and prior_turn is not None and np.any(body):
        # The misfit is the passes' (the refinement, if any, is for the solve with the prior).
        first_options = solve_options
        if solve_options is not None and solve_options.refine_iterations:
            first_options = dataclasses.replace(solve_options, refine_iterations=0)
        first = run(r, t, targets, options=first_options)
        t, r = np.asarray(first.root_translation, float), np.asarray(first.rotations, float)
        w_eff = np.asarray(first.weights, float) * body
        sb = np.where(body, segs, 0)
        n_s = np.bincount(sb, w_eff, len(h))
        miss = np.asarray(first.residuals, float)
        if fit_across:  # the points' misfit across their snakes, as the fit measures it
            miss = np.abs(np.sum((targets - anchors_xy(r, t)) * normals, axis=1))
        ss = np.bincount(sb, w_eff * miss**2, len(h))
        # Segments no point of their own pulls but others do (chain, distal): those points.
        seen = np.where(body & (w_eff > 0), segs, -1)
        for j, ids in enumerate(_influence_sets(h, seen)):
            if n_s[j] <= 0 and len(ids):
                n_s[j], ss[j] = np.sum(w_eff[ids]), np.sum(w_eff[ids] * miss[ids] ** 2)
        var = np.divide(ss, n_s, out=np.zeros(len(h)), where=n_s > 0)
        # No segment's points are taken as more precise than the frame's points together.
        pooled = float(np.sum(w_eff * miss**2)) / max(float(np.sum(w_eff)), 1e-300)
        floor2 = max((float(misfit_floor) * plane.units_per_pixel) ** 2, pooled)
        var = np.where(n_s > 0, np.maximum(var, floor2), 0.0)
        turn2 = float(prior_turn) ** 2
        key_err2 = (np.maximum(h.lengths, 1e-12) * float(prior_turn)) ** 2
        if prior_from_evidence:  # where the segment's own points show the keys' error
            own = np.zeros(len(h), bool)
            own[segs[body & (w_eff > 0)]] = True
            shown = key_turn_from_evidence(h, (t, r), prior.rotations, own, var, n_s)
            turn2 = np.where(own, max(turn2, shown), turn2)
            key_err2 = np.maximum(h.lengths, 1e-12) ** 2 * turn2
        nv = n_s * var
        if silhouette is not None:  # what only the matte shows, weighed by its expected error
            m_s = silhouette.samples_per_segment * silhouette.sw**2
            only = (n_s <= 0) & (m_s > 0)
            nv = np.where(only, m_s * (silhouette.sigma * silhouette.upp) ** 2, nv)
        extra = {
            "prior": KeyPrior(
                prior.rotations,
                prior.root_translation,
                weight=np.asarray(prior.weight, float) * nv / key_err2,
                translation_weight=prior.translation_weight,
            )
        }
    for _ in range(across.iterations if fit_across else 1):
        if fit_across:
            a_xy = anchors_xy(r, t)
            goal = targets.copy()
            diff = targets - a_xy
            d_n = np.sum(diff * normals, axis=1, keepdims=True) * normals
            goal[body] = (a_xy + d_n + across.tangent_weight * (diff - d_n))[body]
        res = run(r, t, goal, **extra)
        t, r = np.asarray(res.root_translation, float), np.asarray(res.rotations, float)
        if fit_across:
            moved = np.max(np.abs(anchors_xy(r, t) - a_xy))
            if moved < across.tolerance * plane.units_per_pixel:
                break
    if pins is not None:  # keyed segments keep their keys at their key frame
        idx, key_r, key_t = pins
        r = r.copy()
        r[idx] = np.where(np.sum(r[idx] * key_r, axis=1, keepdims=True) < 0, -key_r, key_r)
        if key_t is not None:
            t = np.asarray(key_t, float)
    upp = plane.units_per_pixel
    dist = np.array(res.residuals, dtype=float)  # world points: seen moved by the world
    if fit_across:
        a_xy = anchors_xy(r, t)
        dist[body] = np.abs(np.sum((targets - a_xy) * normals, axis=1))[body]
    elif pins is not None and np.any(body):
        a_xy = anchors_xy(r, t)
        dist[body] = np.linalg.norm(targets - a_xy, axis=1)[body]
    residual_px, k = {}, 0
    for n in names:
        m = len(anchors[n][0])
        residual_px[n] = dist[k : k + m] / upp
        k += m
    world = None
    if np.any(~body) and res.world_translation is not None:
        world = WorldMotion(np.asarray(res.world_translation), float(res.world_rotation))
    used = extra.get("prior")
    weights_used = None if used is None else np.broadcast_to(np.asarray(used.weight, float), (len(h),)).copy()
    if turn2 is not None:
        turn2 = np.broadcast_to(np.asarray(turn2, float), (len(h),)).copy()
    return FrameSolve(t, r, residual_px, world, weights_used, n_s, var, turn2)
