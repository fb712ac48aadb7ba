"""The model's state and one pass of the paper's updates over it (3.5).

World frame: X right, Y up, Z the plate normal toward the viewer, world
units. A pass translates the root (3.5.1), then updates the segments depth
after depth from the root (3.5.2 in-plane, then 3.5.3 out-of-plane), each
update carrying the segment's descendants and their anchors.
"""

from __future__ import annotations

import copy
from collections import OrderedDict

import numpy as np

from .. import rotations as rot
from ..kinematics import Hierarchy, _fk_by_depth
from ._matrices import _matrix_rotvecs, _mv, _rot_about_xy, _rot_z, _rotvec_matrices
from ._robust import _GroupedScale
from ._updates import _canonical_frames, _in_plane_angles, _out_of_plane, _translation

#: Smallest squared projected length of a segment, as a fraction of its squared length, in the
#: key prior's weight (a segment along the view direction counts as this foreshortened).
_MIN_PROJ2 = 0.01


def _influence_sets(hierarchy: Hierarchy, seg: np.ndarray) -> list:
    """Per segment, the indices of the points that pull on it (read-only arrays).

    Influence follows ``hierarchy.influence`` (section 3.5): "own" points
    anchored to the segment; "chain" points anchored to a segment of its
    super-segment (:meth:`Hierarchy.chain_members`) at or below it; "distal"
    points anchored to it or any descendant. A rotation of a segment only
    moves anchors at or below it, so chain members above it never pull it.
    Points with a negative segment (the world, or left out) pull nothing. Made once
    per hierarchy and set of segments (the latest :data:`_INFLUENCE_SIZE` are kept).
    """
    seg = np.asarray(seg)
    key = (id(hierarchy), seg.dtype.str, seg.tobytes())
    got = _cached(_INFLUENCE, key, lambda: (hierarchy, _make_influence_sets(hierarchy, seg)), _INFLUENCE_SIZE)
    if got[0] is not hierarchy:  # cannot happen while the entry holds it; be safe
        _INFLUENCE.pop(key, None)
        return _influence_sets(hierarchy, seg)
    return got[1]


def _make_influence_sets(h: Hierarchy, seg: np.ndarray) -> list:
    """:func:`_influence_sets`, made: one ``(N, P)`` table of who pulls whom."""
    n = len(h)
    _, _, in_desc, chain = _hierarchy_tables(h)
    model = seg >= 0
    seg_m = np.where(model, seg, 0)
    use = in_desc[:, seg_m] & model  # "distal": the point is at or below the segment
    own = np.array([i for i in range(n) if h.influence[i] == "own"], dtype=int)
    if len(own):
        use[own] = model & (seg[None, :] == own[:, None])
    ch = np.array([i for i in range(n) if h.influence[i] == "chain"], dtype=int)
    if len(ch):
        use[ch] &= chain[ch][:, seg_m]
    rows, cols = np.nonzero(use)
    cols.flags.writeable = False
    return np.split(cols, np.cumsum(np.bincount(rows, minlength=n))[:-1])


class _Level:
    """Index tables of one depth of the hierarchy (siblings never move each other).

    Built once per solve. ``segs`` are the level's segments; ``infl`` /
    ``infl_lab`` the points pulling on them and the level position of the
    segment each pulls; ``moved_*`` the segments and points each level
    segment carries (itself and below, with the level position of the
    carrier); ``in_any`` / ``out_any`` whether any pulling point drives an
    in-plane / out-of-plane update; ``oop`` per segment whether it is turned
    out of plane by any point; ``group`` ``(k, n)`` 1 where point ``j`` pulls
    level segment ``i``; ``lim`` the segments with joint limits on; ``init``
    (set by :class:`_ModelSolver`) their initial local rotations ``(k, 3, 3)``.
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
        # The same rows of the solver's stacked joints and anchors ``V`` (joints first).
        self.moved_rows = np.concatenate([self.moved_segs, n + self.moved_pts])
        self.moved_rows_lab = np.concatenate([self.moved_lab, self.moved_pts_lab])
        ids = [infl[s][pull[infl[s]]] for s in segs]  # weight-0 points never pull
        self.infl = np.concatenate(ids).astype(int) if ids else np.zeros(0, int)
        self.infl_lab = (
            np.concatenate([np.full(len(x), j) for j, x in enumerate(ids)]) if ids else np.zeros(0, int)
        )
        self.f_in = f_in[self.infl].astype(float)
        self.f_out = f_out[self.infl].astype(float)
        self.in_any = bool(np.any(self.f_in > 0))
        self.in_all = bool(np.all(self.f_in == 1.0))  # w * f_in is w itself
        self.out_any = bool(np.any(self.f_out > 0))
        self.oop = np.bincount(self.infl_lab, self.f_out, self.k) > 0
        # Per-segment sums over the pulling points as one product: (k, n) indicators.
        self.group = (self.infl_lab[None, :] == np.arange(self.k)[:, None]).astype(float)
        self.parents = h.parents[segs]
        self.is_root = bool(segs[0] == 0)
        self.eyes = np.tile(np.eye(3), (self.k, 1, 1))
        self.axes = h.axes[segs]
        self.lim = lim_on[segs]
        self.lim_any = bool(np.any(self.lim))


def _depth_tables(h: Hierarchy) -> tuple[np.ndarray, np.ndarray]:
    """Depth of each segment ``(N,)`` and its ancestor at every depth ``(D, N)`` (-1: none)."""
    return _hierarchy_tables(h)[:2]


#: Tables of the hierarchies solved lately (:func:`_hierarchy_tables`), by ``id``; each
#: entry holds its hierarchy, so the ``id`` is not reused while it is cached.
_HIERARCHY_TABLES: OrderedDict = OrderedDict()
#: Solver tables of the point sets solved lately (:func:`_static_tables`).
_STATIC_TABLES: OrderedDict = OrderedDict()
#: How many entries each of those caches keeps (least recently used dropped first).
_CACHE_SIZE = 8
#: Influence sets of the point sets solved lately (:func:`_influence_sets`), and how many are
#: kept (a track's visible points change from frame to frame, and come back).
_INFLUENCE: OrderedDict = OrderedDict()
_INFLUENCE_SIZE = 64


def _cached(cache: OrderedDict, key, make, size: int = _CACHE_SIZE):
    """``cache[key]``, made by ``make()`` when missing; the cache keeps ``size`` entries."""
    got = cache.get(key)
    if got is None:
        got = cache[key] = make()
        while len(cache) > size:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return got


def _hierarchy_tables(h: Hierarchy) -> tuple:
    """Per-hierarchy index tables, made once per hierarchy (read-only: never write into them).

    Returns ``(depth (N,), anc_at (D, N), in_desc (N, N), chain (N, N))``: the depths and
    ancestors at every depth of :func:`_depth_tables`; ``in_desc[i, j]`` true where ``j`` is
    ``i`` or below it; ``chain[i, j]`` true where ``j`` shares ``i``'s super-segment
    (:meth:`Hierarchy.chain_members`).
    """

    def make():
        n = len(h)
        depth = h.depths()
        anc_at = np.full((depth.max() + 1, n), -1)
        for j in range(n):
            k = j
            while k >= 0:
                anc_at[depth[k], j] = k
                k = h.parents[k]
        in_desc = np.zeros((n, n), dtype=bool)
        chain = np.zeros((n, n), dtype=bool)
        for i in range(n):
            in_desc[i, h.descendants(i)] = True
            chain[i, h.chain_members(i)] = True
        for a in (depth, anc_at, in_desc, chain):
            a.flags.writeable = False
        return h, depth, anc_at, in_desc, chain

    got = _cached(_HIERARCHY_TABLES, id(h), make)
    if got[0] is not h:  # cannot happen while the entry holds h; be safe
        _HIERARCHY_TABLES.pop(id(h), None)
        return _hierarchy_tables(h)
    return got[1:]


def _static_tables(h, seg, pull, f_t, f_in, f_out, lim_on, min_points) -> dict:
    """What :class:`_ModelSolver` builds from the points' segments and flags alone, made once
    per distinct set (a track solves the same anchors frame after frame, twice a frame).

    Returns a dict with the levels (templates: :class:`_ModelSolver` copies them before it
    adds its own fields), ``idx_t``, the robust ``scale`` and ``any_out``; entries are
    read-only and shared by every solve of the same inputs (a :class:`_NewtonStep` may add
    its tables under ``"newton"``).
    """
    key = (id(h), int(min_points)) + tuple(
        (a.dtype.str, a.shape, a.tobytes()) for a in (seg, pull, f_t, f_in, f_out, lim_on)
    )

    def make():
        infl = _influence_sets(h, seg)
        depth, anc_at = _depth_tables(h)
        levels = [
            _Level(h, np.flatnonzero(depth == d), anc_at[d], seg, infl, pull, f_in, f_out, lim_on)
            for d in range(depth.max() + 1)
        ]
        return {
            "h": h,
            "levels": levels,
            "idx_t": np.flatnonzero(f_t & pull),
            "scale": _GroupedScale(seg, pull, min_points),
            "any_out": any(lv.out_any for lv in levels),
        }

    got = _cached(_STATIC_TABLES, key, make)
    if got["h"] is not h:
        _STATIC_TABLES.pop(key, None)
        return _static_tables(h, seg, pull, f_t, f_in, f_out, lim_on, min_points)
    return got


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

    Parameters
    ----------
    h : Hierarchy
    q : ndarray, shape (N, 4)
        Initial joint rotations (x, y, z, w), normalised.
    tr : ndarray, shape (3,)
        Initial root translation, world units.
    seg, loc, tgt : ndarray, shapes (P,), (P, 3), (P, 2)
        The model points' anchor segments, anchors in their segment frames
        and targets on the plate (world motion removed), world units.
    f_t, f_in, f_out : ndarray of bool, shape (P,)
        Which updates each point drives (translation, in-plane, out-of-plane).
    w_user : ndarray, shape (P,)
        Caller weights; points with weight 0 never pull.
    options : SolveOptions
    rkw : dict
        Robust-weight keywords (``mode``, ``k``, ``min_scale``, ``min_points``).
    prior : tuple or None
        The key prior (:class:`fauna_usd.solve.KeyPrior`) as ``(local key
        rotation matrices (N, 3, 3), key root translation (3,), per-segment
        tip weights (N,), translation weight)``; None: no prior.
    """

    def __init__(self, h, q, tr, seg, loc, tgt, f_t, f_in, f_out, w_user, options, rkw, prior=None):
        self.h, self.seg, self.loc, self.tgt = h, seg, loc, tgt
        self.w_user, self.options = w_user, options
        self.rkw = {key: v for key, v in rkw.items() if key != "min_points"}
        pull = w_user > 0
        lim_on = h.limits_enabled & bool(options.joint_limits)
        #: The tables shared with every solve of the same points and flags (:func:`_static_tables`).
        self.static = _static_tables(h, seg, pull, f_t, f_in, f_out, lim_on, options.robust_min_points)
        self.levels = [copy.copy(lv) for lv in self.static["levels"]]  # per-solve fields below
        self.idx_t = self.static["idx_t"]
        self.scale = self.static["scale"]
        self.any_out = self.static["any_out"]
        # Only out-of-plane turns and joint-limit clamps leave a path-dependent twist.
        self.keep_twist = self.any_out or bool(np.any(lim_on))
        self.local = rot.to_matrix(q)
        self.local_init = self.local.copy()
        for lv in self.levels:
            lv.init = self.local_init[lv.segs]
        self.tr = np.array(tr, dtype=float)
        #: Joint positions and world anchors stacked (``wp`` and ``A`` are views of it), so
        #: one product moves a level's joints and anchors.
        self.V = np.empty((len(h) + len(seg), 3))
        self.wp, self.A = self.V[: len(h)], self.V[len(h) :]
        self.tgt_t = tgt[self.idx_t]
        for lv in self.levels:
            lv.tgt_ids = tgt[lv.infl]
        self.frames()
        L0 = _mv(self.wr, h.axes)
        self.side0 = np.sign(L0[:, 2])  # side of the plate each axis points to, initially
        # Scale of each segment's rotation parameters (turn times length: world units).
        self.reach = np.maximum(h.lengths, 0.1 * max(float(np.mean(h.lengths)), 1e-12))
        #: Segments the last pass clamped to a joint limit.
        self.clamped = np.zeros(len(h), dtype=bool)
        self.prior_local, self.prior_tw = None, 0.0
        if prior is not None:
            self.prior_local, key_t, pw, self.prior_tw = prior
            self.prior_root = h.rest_offsets[0, :2] + key_t[:2]
            for lv, tab in zip(self.levels, self._prior_tables(pw > 0)):
                lv.prior_k, lv.prior_in, lv.prior_in_all, lv.prior_tip, lv.prior_sk, lv.prior_lab = tab
                lv.prior_wk = pw[lv.prior_sk]
                lv.prior_key = self.prior_local[lv.prior_sk]
                lv.prior_init = self.prior_local[lv.segs]

    def _prior_tables(self, held: np.ndarray) -> list:
        """Per level, the key prior's index tables for the segments ``held (N,)`` (a tip
        weight above 0), made once per set and kept with the static tables.

        Each is ``(prior_k, prior_in, prior_in_all, prior_tip, prior_sk, prior_lab)``: the
        level positions of the held segments that points pull, whether any of their points
        turns them in the plate (and whether all do), their tips in their frames, their
        segments, and the labels of the real then the virtual points."""
        cache = self.static.setdefault("prior", {})
        key = held.tobytes()
        got = cache.get(key)
        if got is not None:
            return got
        h = self.h
        got = []
        for lv in self.levels:
            npts = np.bincount(lv.infl_lab, minlength=lv.k)
            prior_k = np.flatnonzero((npts > 0) & held[lv.segs])
            prior_in = (np.bincount(lv.infl_lab, lv.f_in, lv.k) > 0)[prior_k]
            sk = lv.segs[prior_k]
            tip = h.axes[sk] * h.lengths[sk, None]
            # The virtual points' labels after the real ones (the same every pass of this solve).
            lab = np.concatenate([lv.infl_lab, prior_k])
            got.append((prior_k, prior_in, bool(np.all(prior_in)), tip, sk, lab))
        if len(cache) >= 64:
            cache.clear()
        cache[key] = got
        return got

    # --- state ------------------------------------------------------------------
    def frames(self):
        """World frames and anchors from ``local`` and ``tr`` (forward kinematics by depth)."""
        self.wr, wp = _fk_by_depth(self.h, self.local, self.h.rest_offsets[0] + self.tr, False)
        self.wp[...] = wp
        self.A[...] = _mv(self.wr[self.seg], self.loc) + wp[self.seg]

    def params(self) -> np.ndarray:
        """Pose as one vector: root translation, then per segment the rotation
        vector of its local rotation relative to the initial one times its reach
        (world units throughout, so no parameter dominates the acceleration)."""
        rel = self.local_init.swapaxes(1, 2) @ self.local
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
        res = np.sqrt(((self.A[:, :2] - self.tgt) ** 2).sum(axis=1))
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
            F = _translation(wt, self.tgt_t, self.A[idx_t])
            if self.prior_tw > 0:  # the key prior's virtual translate point at the root joint
                F = (swt * F + self.prior_tw * (self.prior_root - self.wp[0, :2])) / (swt + self.prior_tw)
            self.tr[:2] += F
            self.V[:, :2] += F  # joints and anchors
            if self.options.root_pivot == "centroid":
                centroid = (wt[:, None] * self.A[idx_t]).sum(0) / swt
        pending = []  # the levels' new local rotations, made at once below
        for lv in self.levels:
            self.update_level(lv, w, centroid if lv.is_root else None, pending)
        self._set_locals(pending)
        step = float(np.sqrt(((self.A - A0) ** 2).sum(axis=1).max())) if len(A0) else 0.0
        return step, w

    def _set_locals(self, pending: list):
        """The new local rotations ``Wp^T R W`` of the levels :meth:`move` deferred, one
        product for all (``pending``: its ``(segments, Wp, R, W)`` per level)."""
        if not pending:
            return
        if len(pending) == 1:
            segs, Wp, R, W = pending[0]
        else:
            segs, Wp, R, W = (np.concatenate(a) for a in zip(*pending))
        self.local[segs] = Wp.swapaxes(1, 2) @ R @ W

    def update_level(self, lv, w, centroid, pending=None):
        """In-plane then out-of-plane update of every segment of one depth (3.5.2, 3.5.3).
        ``pending``: as for :meth:`move`.

        Without a twist to keep, the level's motion starts as the identity and ``R`` / ``t``
        stay None until an update makes them (``I @ X`` is ``X + 0.0``, ``0 - x`` is ``-x``
        with +0: the values of the products with the identity, without the products)."""
        segs, k = lv.segs, lv.k
        ids, lab = lv.infl, lv.infl_lab
        L = None
        if self.keep_twist:  # the initial twist, and the initial side of the plate
            Wp = self.parent_rots(lv)
            flip = np.where(lv.oop, self.side0[segs], 0.0) if lv.out_any else None
            R, L = _canonical_frames(lv, self.wr, Wp, flip)
            O = self.wp[segs]
            t = O - _mv(R, O)
            Ai = _mv(R[lab], self.A[ids]) + t[lab]
        elif len(ids) == 0:
            return
        else:
            Wp = self.parent_rots(lv)
            R = t = None  # the identity
            O = self.wp[segs]
            Ai = self.A[ids]
        if len(ids):
            if centroid is not None:
                ctr = O.copy()
                ctr[0] = centroid
            else:
                ctr = O  # never written to
            # (The out-of-plane update's inputs, w_out, group and the turned anchors, are
            # made only where it runs.)
            w_ids = w[ids]
            w_in = w_ids if lv.in_all else w_ids * lv.f_in
            group, tg = lv.group, lv.tgt_ids
            w_out = w_ids * lv.f_out if lv.out_any else None
            if self.prior_local is not None and len(lv.prior_k):
                # The key prior: a virtual point at each segment's tip, its target the tip
                # with the key's local rotation under the current parent (KeyPrior).
                pk = lv.prior_k
                sk = lv.prior_sk
                Opk = O[pk]
                now = self.wr[sk] + 0.0 if R is None else R[pk] @ self.wr[sk]
                tip_now = Opk + _mv(now, lv.prior_tip)
                tip_key = Opk + _mv(Wp[pk] @ lv.prior_key, lv.prior_tip)
                lab = lv.prior_lab
                Ai = np.concatenate([Ai, tip_now])
                tg = np.concatenate([tg, tip_key[:, :2]])
                # The key's tip error is the whole segment's length times its turn, of which
                # the plate shows the projected part: the prior counts at the full length
                # (its r^2 weight L^2, not the projected length's), so it holds a segment
                # turned out of the plate more than one in it.
                d = tip_now - Opk
                dd = d * d
                full = dd.sum(axis=1)
                proj = np.maximum(dd[:, 0] + dd[:, 1], _MIN_PROJ2 * full)
                wp = lv.prior_wk * full / np.where(proj > 0, proj, 1.0)
                w_in = np.concatenate([w_in, wp if lv.prior_in_all else wp * lv.prior_in])
                if lv.out_any:
                    w_out = np.concatenate([w_out, wp * lv.oop[pk]])
                    onehot = np.zeros((k, len(pk)))
                    onehot[pk, np.arange(len(pk))] = 1.0
                    group = np.concatenate([group, onehot], axis=1)
            if lv.in_any:  # 3.5.2 image-plane rotation about world Z: r^2-weighted mean angle
                th = _in_plane_angles(k, lab, w_in, ctr[lab, :2], Ai, tg)
                Rz = _rot_z(th)
                R = Rz + 0.0 if R is None else Rz @ R
                t = _mv(Rz, (0.0 if t is None else t) - ctr) + ctr
                if lv.out_any:
                    c_lab = ctr[lab]
                    Ai = _mv(Rz[lab], Ai - c_lab) + c_lab
                if L is not None:
                    L = _mv(Rz, L)
            if lv.out_any:  # 3.5.3 out-of-plane rotation about (world Z) x (projected axis)
                phi, axis = _out_of_plane(group, L, lab, w_out, ctr, Ai, tg, self.side0[segs])
                Rn = _rot_about_xy(axis[:, 0], axis[:, 1], np.cos(phi), np.sin(phi))
                R = Rn @ R
                t = _mv(Rn, t - ctr) + ctr
            if lv.is_root:  # the root's joint keeps its depth (Z is not seen)
                if R is None:
                    R, t = lv.eyes.copy(), np.zeros((k, 3))
                t[0, 2] += O[0, 2] - (R[0] @ O[0] + t[0])[2]
        if R is None:  # no update ran: the identity motion
            R, t = lv.eyes.copy(), np.zeros((k, 3))
        self.move(lv, R, t, Wp, pending)

    def parent_rots(self, lv):
        """World rotations ``(k, 3, 3)`` of the level segments' parents (identity for the root)."""
        if lv.is_root:
            return lv.eyes
        return self.wr[lv.parents]

    def move(self, lv, R, t, Wp=None, pending=None):
        """Apply the level's world motions ``x -> R x + t`` to each level segment,
        its descendants and their anchors; clamp to the joint limits first. ``Wp``: the
        level's :meth:`parent_rots` (made here if not given). With a ``pending`` list and
        no joint limits on the level, the level's new local rotations are left to
        :meth:`_set_locals` (nothing reads them before the pass ends; the parents' world
        rotations and the level's own before this motion do not change until then)."""
        segs, wr, wp = lv.segs, self.wr, self.wp
        if Wp is None:
            Wp = self.parent_rots(lv)
        if pending is not None and not lv.lim_any:
            pending.append((segs, Wp, R, wr[segs]))
        else:
            new_local = Wp.swapaxes(1, 2) @ R @ wr[segs]
            if lv.lim_any:
                R, t = self.clamp(lv, R, t, Wp, new_local)
            self.local[segs] = new_local
        ms = lv.moved_segs
        if lv.is_root:
            self.tr += R[0] @ wp[0] + t[0] - wp[0]
        wr[ms] = R[lv.moved_lab] @ wr[ms]
        rows, rl = lv.moved_rows, lv.moved_rows_lab  # joints and anchors at once
        self.V[rows] = _mv(R[rl], self.V[rows]) + t[rl]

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
        R[lim] = Wp[lim] @ new_local[lim] @ self.wr[S].swapaxes(1, 2)
        t[lim] = moved_o[lim] - _mv(R[lim], O[lim])
        return R, t

    def finish(self):
        """Give the returned pose its twist: the initial pose's (see :func:`_canonical_frames`),
        or with a key prior the key's, by the shortest turn onto each solved axis."""
        if self.prior_local is None and not self.keep_twist:
            return
        pending = []
        for lv in self.levels:
            Wp = self.parent_rots(lv)
            if self.prior_local is not None:
                R, _ = _canonical_frames(lv, self.wr, Wp, None, init=lv.prior_init, minimal=True)
            else:
                R, _ = _canonical_frames(lv, self.wr, Wp, None)
            O = self.wp[lv.segs]
            self.move(lv, R, O - _mv(R, O), Wp, pending)
        self._set_locals(pending)
