"""Joint refinement of a solved pose: Levenberg-Marquardt on the passes' own objective.

The closed-form passes (3.5) update one segment at a time from the points
that pull it, which converges to a fixed point of the passes, not always to
the minimum of the weighted anchor-to-point error over the whole pose. This
module minimises, over the rotations of the segments the passes turn (those
whose influence set, ``hierarchy.influence``, has a pulling point; about
world Z, with their twist, or in 3D) and the root's translation parallel to
the plate at once,

``E = sum_i w_i |P_i - A_i^xy|^2 + sum_s wk_s L_s^2 |log(R_s K_s^T)|^2
+ wt |x_root^xy - k_root^xy|^2``

(world units squared): the contour points' error on the plate with the
passes' last (robust) weights ``w_i``, and the key prior as residuals (each
segment's local rotation ``R_s`` against the key's ``K_s`` at its length
``L_s``, the tip point of :class:`fauna_usd.solve.KeyPrior` in rotation
form, with its twist and out-of-plane turn, which the plate does not show;
the root joint against its key position). Jacobians are closed form: a
world turn ``omega`` of segment ``j`` moves a point ``A`` below it by
``omega x (A - O_j)``.
"""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..kinematics import Hierarchy, _fk_by_depth, to_world
from ._matrices import _matrix_rotvecs, _rotvec_matrices
from ._model import _hierarchy_tables, _influence_sets

#: Largest turn (radians) of one step of any segment; a longer step is scaled down.
_MAX_TURN = 0.3


def _ancestor_table(h: Hierarchy) -> np.ndarray:
    """``(N, N)`` bool, ``[s, j]`` true where ``j`` is ``s`` or one of its ancestors."""
    return _hierarchy_tables(h)[2].T  # made once per hierarchy; read-only


class _Problem:
    """Residuals and Jacobian of the refinement (see the module docstring).

    Parameters
    ----------
    h : Hierarchy
    seg, loc, tgt, w : ndarray, shapes (P,), (P, 3), (P, 2), (P,)
        Model points: anchor segments, anchors in segment frames, targets on
        the plate (world units) and weights (points with 0 are dropped).
    prior : tuple or None
        ``(key local rotation matrices (N, 3, 3), key root translation (3,),
        tip weights (N,), translation weight)`` as :class:`_ModelSolver` takes it.
    silhouette : fauna_usd.solve._silhouette.Silhouette or None
        The frame's matte term (its residuals follow the points' and the prior's).
        Segments with outline samples and a prior weight are freed too.
    world : tuple or None
        The frame's world motion ``(translation (2,), rotation)`` for the silhouette.
    """

    def __init__(self, h, seg, loc, tgt, w, prior, silhouette=None, world=None):
        keep = w > 0
        self.h, self.seg, self.loc, self.tgt = h, seg[keep], loc[keep], tgt[keep]
        self.sw = np.sqrt(w[keep])
        anc = _ancestor_table(h)
        # The passes' degrees of freedom: the segments whose influence set has a pulling
        # point (hierarchy.influence); the others keep their pose, as in the passes.
        infl = _influence_sets(h, self.seg)
        pulled = np.array([len(infl[s]) > 0 for s in range(len(h))])
        self.sil, self.world = silhouette, world
        if silhouette is not None and prior is not None:
            # What the silhouette constrains and the key prior holds (never without it).
            pulled |= (silhouette.samples_per_segment > 0) & (np.asarray(prior[2], float) > 0)
        self.anc = anc
        self.free = np.flatnonzero(pulled)
        self.scales = None
        self._free_par = None  # (parent exists, parent index) of the free segments
        self.chain = anc[self.seg][:, self.free]  # (P, F) point below free segment
        self.prior = prior
        if prior is not None:
            K, kt, pw, tw = prior
            self.K = K[self.free]
            self.pw = np.sqrt(np.asarray(pw, float)[self.free]) * h.lengths[self.free]
            self.key_root = h.rest_offsets[0, :2] + kt[:2]
            self.tw = np.sqrt(tw)

    def _parent_rots(self, wr):
        """World rotations ``(F, 3, 3)`` of the free segments' parents (identity for the root)."""
        if self._free_par is None:
            par = self.h.parents[self.free]
            self._free_par = ((par >= 0)[:, None, None], np.maximum(par, 0))
        has, par = self._free_par
        return np.where(has, wr[par], np.eye(3))

    def fk(self, local, tr):
        """World rotations ``(N, 3, 3)`` and joint positions ``(N, 3)`` from local
        rotation matrices, depth after depth (no quaternions). The last call's result
        is kept and returned again for the same ``local`` and ``tr`` objects (the
        refinement never writes into a pose it has made: :meth:`step` copies)."""
        last = getattr(self, "_fk_last", None)
        if last is not None and last[0] is local and last[1] is tr:
            return last[2]
        wr, wp = _fk_by_depth(self.h, local, self.h.rest_offsets[0] + tr, True)
        self._fk_last = (local, tr, (wr, wp))
        return wr, wp

    def residuals(self, local, tr, jac=False, out_of_plane=True, twist=True):
        """Stacked residual vector (world units) and, with ``jac``, its Jacobian:
        columns root X, Y, then per free segment a world-frame turn, about X, Y
        and Z (``out_of_plane``) or about Z only."""
        h = self.h
        wr, wp = self.fk(local, tr)
        A = to_world(wr, wp, self.seg, self.loc)
        r = [((A[:, :2] - self.tgt) * self.sw[:, None]).reshape(-1)]
        if self.prior is not None:
            rel = local[self.free] @ self.K.swapaxes(1, 2)
            r.append((_matrix_rotvecs(rel) * self.pw[:, None]).reshape(-1))
            r.append(self.tw * (wp[0, :2] - self.key_root))
        if self.sil is not None:
            if self.scales is None:  # fixed at the start pose: the objective does not move
                self.scales = self.sil.robust_scales(wr, wp, self.world)
            rs, X, xs, rows, grads = self.sil.residuals(wr, wp, self.world, self.scales)
            r.append(rs)
        if not jac:
            return np.concatenate(r)
        F, P = len(self.free), len(self.seg)
        c = 3
        Jd = self._point_jacobian(A, wp, self.chain)
        J = [(Jd * self.sw[:, None, None]).reshape(2 * P, -1)]
        if self.prior is not None:
            # local = Wp^T exp(omega) Wp local: a parent-frame turn Wp^T omega (first order).
            Wp = self._parent_rots(wr)
            Wt = Wp.swapaxes(1, 2) * self.pw[:, None, None]  # (F, 3, 3)
            Jp = np.zeros((F, 3, 2 + c * F))
            k = np.arange(F)
            for a in range(3):
                Jp[k, :, 2 + 3 * k + a] = Wt[:, :, a]
            J.append(Jp.reshape(3 * F, -1))
            Jr = np.zeros((2, 2 + c * F))
            Jr[0, 0] = Jr[1, 1] = self.tw
            J.append(Jr)
        if self.sil is not None:
            Jx = self._point_jacobian(X, wp, self.anc[xs][:, self.free])
            J.append(np.einsum("rc,rck->rk", grads, Jx[rows]))
        J = np.concatenate(J)
        if not out_of_plane:  # per segment a turn about world Z (and one about its own axis)
            Jf = J[:, 2:].reshape(len(J), F, 3)
            cols = [Jf[..., 2]]
            if twist:
                self.twist_axes = np.einsum("fab,fb->fa", wr[self.free], h.axes[self.free])
                cols.append(np.einsum("rfa,fa->rf", Jf, self.twist_axes))
            J = np.concatenate([J[:, :2], np.stack(cols, -1).reshape(len(J), -1)], 1)
        return np.concatenate(r), J

    def _point_jacobian(self, A, wp, chain):
        """``(P, 2, 2 + 3F)``: plate X, Y of world points ``A (P, 3)`` against root X, Y and
        the free segments' world turns (``chain (P, F)``: the point lies below the segment)."""
        F = len(self.free)
        Jd = np.zeros((len(A), 2, 2 + 3 * F))
        Jd[:, 0, 0] = Jd[:, 1, 1] = 1.0
        d = A[:, None, :] - wp[self.free][None, :, :]  # (P, F, 3)
        d = d * chain[:, :, None]
        # d(omega x d)/d omega = -[d]_x ; rows x: (0, d_z, -d_y), y: (-d_z, 0, d_x)
        Jd[:, 0, 3::3], Jd[:, 0, 4::3] = d[..., 2], -d[..., 1]
        Jd[:, 1, 2::3], Jd[:, 1, 4::3] = -d[..., 2], d[..., 0]
        return Jd

    def step(self, local, tr, x):
        """Apply parameter step ``x`` (root X/Y, world turns): new ``(local, tr)``."""
        wr, _ = self.fk(local, tr)
        tr = tr.copy()
        tr[:2] += x[:2]
        om = x[2:].reshape(-1, 3)
        Wp = self._parent_rots(wr)
        eta = np.einsum("fba,fb->fa", Wp, om)  # Wp^T omega
        local = local.copy()
        local[self.free] = _rotvec_matrices(eta) @ local[self.free]
        return local, tr


def refine_pose(
    h,
    q,
    tr,
    seg,
    loc,
    tgt,
    w,
    prior=None,
    *,
    iterations=20,
    tol=1e-9,
    out_of_plane=False,
    twist=False,
    silhouette=None,
    world=None,
):
    """Levenberg-Marquardt refinement of a pose on the module's objective.

    Parameters
    ----------
    h : Hierarchy
    q : ndarray, shape (N, 4)
        Starting joint rotations (x, y, z, w), e.g. the passes' result.
    tr : ndarray, shape (3,)
        Starting root translation, world units (its Z is kept).
    seg, loc, tgt, w
        Model points as for :class:`_Problem` (weights fixed during the refinement).
    prior : tuple or None
        The key prior as :class:`_ModelSolver` takes it.
    iterations : int
        Most Levenberg-Marquardt steps (default 20).
    tol : float
        Stop when a step lowers the objective by less than this fraction.
    out_of_plane : bool
        Whether segments turn in 3D (True) or only about world Z, the
        passes' image-plane rotation without their out-of-plane update
        (False, default).
    twist : bool
        Without ``out_of_plane``: also turn each segment about its own
        longitudinal axis (its twist, seen only through off-axis children;
        the key prior holds it). Default False: the twist stays.
    silhouette : fauna_usd.solve._silhouette.Silhouette, optional
        The frame's matte: its residuals join the objective, and segments
        it constrains that the key prior holds (a tip weight above 0) turn
        too, also where no point pulls them. Default None: none.
    world : tuple, optional
        The frame's world motion ``(translation (2,), rotation)``, for the silhouette.

    Returns
    -------
    q : ndarray, shape (N, 4)
    tr : ndarray, shape (3,)
    energies : tuple of float
        The objective before and after, world units squared.
    """
    pb = _Problem(h, seg, loc, tgt, w, prior, silhouette, world)
    local = rot.to_matrix(rot.normalize(np.asarray(q, float)))
    tr = np.array(tr, dtype=float)
    if len(pb.free) == 0:
        return rot.from_matrix(local), tr, (0.0, 0.0)
    kw = {"out_of_plane": out_of_plane, "twist": twist}
    r, J = pb.residuals(local, tr, jac=True, **kw)
    e0 = e = float(r @ r)
    lam = 1e-3
    for _ in range(int(iterations)):
        if silhouette is None:
            JtJ, g = J.T @ J, J.T @ r
        else:  # tall: BLAS's threads on shared cores cost 100x a plain sum (0.1 s a product)
            JtJ, g = np.einsum("ri,rj->ij", J, J), np.einsum("ri,r->i", J, r)
        dg = np.maximum(np.diag(JtJ), 1e-12 * max(np.max(np.diag(JtJ)), 1e-30))
        improved = False
        for _ in range(8):
            try:
                x = -np.linalg.solve(JtJ + lam * np.diag(dg), g)
                if not out_of_plane:  # Z turns (and twists) -> world turn vectors
                    y = x[2:].reshape(len(pb.free), -1)
                    om = y[:, 1:] * pb.twist_axes if twist else np.zeros((len(y), 3))
                    om[:, 2] += y[:, 0]
                    x = np.concatenate([x[:2], om.reshape(-1)])
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            turn = np.max(np.linalg.norm(x[2:].reshape(-1, 3), axis=1)) if len(x) > 2 else 0.0
            if turn > _MAX_TURN:
                x *= _MAX_TURN / turn
            nl, nt = pb.step(local, tr, x)
            nr = pb.residuals(nl, nt)
            ne = float(nr @ nr)
            if ne < e:
                improved = True
                break
            lam *= 10.0
        if not improved:
            break
        local, tr = nl, nt
        gain = (e - ne) / max(e, 1e-300)
        e = ne
        lam = max(lam / 10.0, 1e-9)
        if gain < tol:
            break
        r, J = pb.residuals(local, tr, jac=True, **kw)
    return rot.from_matrix(local), tr, (e0, e)


def objective(h, q, tr, seg, loc, tgt, w, prior=None):
    """The refinement's objective at a pose, world units squared (data, prior) terms."""
    pb = _Problem(h, seg, loc, tgt, w, prior)
    local = rot.to_matrix(rot.normalize(np.asarray(q, float)))
    r = pb.residuals(local, np.asarray(tr, float))
    nd = 2 * len(pb.seg)
    return float(r[:nd] @ r[:nd]), float(r[nd:] @ r[nd:])
