"""Newton steps on the fixed-point equations of the passes (acceleration "newton").

World frame: X right, Y up, Z the plate normal toward the viewer, world
units; turns in radians.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import _fk_levels
from ._matrices import _mv, _rot_about_xy, _rot_z
from ._model import _depth_tables, _ModelSolver
from ._updates import _MAX_TILT, _MIN_TILT


class _Tables:
    """Attribute holder for :meth:`_NewtonStep._tables`."""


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
    "distal". The tables are built once per set of points and flags.
    """

    def __init__(self, s: _ModelSolver):
        # The tables depend on the points and flags only: shared by every solve of them
        # (:func:`fauna_usd.solve._model._static_tables`), never written to.
        tables = s.static.get("newton")
        if tables is None:
            tables = s.static["newton"] = self._tables(s)
        self.__dict__.update(tables)

    @staticmethod
    def _tables(s: _ModelSolver) -> dict:
        """The step's index tables for solver ``s`` (the attributes of a _NewtonStep)."""
        self = _Tables()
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
        self.drive_in = drive_in[self.j_in].T  # (P, n_in)
        self.drive_out = drive_out[self.j_out].T  # (P, n_out)
        self.drive_t = np.zeros(p)
        self.drive_t[s.idx_t] = 1.0
        self.n_t = 2 if len(s.idx_t) else 0
        self.dof = self.n_t + len(self.j_in) + len(self.j_out)
        #: Segment of each degree of freedom (-1: the root's translation).
        self.dof_seg = np.concatenate([np.full(self.n_t, -1), self.j_in, self.j_out])
        return vars(self)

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
        r = A[:, :2] - tgt  # (P, 2)
        cols, drive = [], []
        if self.n_t:
            cols.append(np.broadcast_to(np.eye(2), (len(A), 2, 2)))
            drive.append(np.repeat(self.drive_t[:, None], 2, axis=1))
        b_in = None
        if len(self.j_in):
            a = A[:, None, :2] - piv[None, self.j_in, :2]  # (P, n_in, 2)
            m = self.anc[:, self.j_in]
            cols.append(np.stack([-a[..., 1] * m, a[..., 0] * m], axis=1))
            drive.append(self.drive_in)
            # the passes' own in-plane equation: sum w r^2 theta (3.5.2)
            v = tgt[:, None, :] - piv[None, self.j_in, :2]
            theta = np.arctan2(
                a[..., 0] * v[..., 1] - a[..., 1] * v[..., 0], a[..., 0] * v[..., 0] + a[..., 1] * v[..., 1]
            )
            wd = w[:, None] * self.drive_in
            b_in = -(wd * (a[..., 0] ** 2 + a[..., 1] ** 2) * theta).sum(axis=0)
        if len(self.j_out):
            L = _mv(s.wr[self.j_out], s.h.axes[self.j_out])
            lp = np.hypot(L[:, 0], L[:, 1])
            u = L[:, :2] / np.where(lp > 1e-6, lp, 1.0)[:, None]
            az = (A[:, None, 2] - piv[None, self.j_out, 2]) * self.anc[:, self.j_out]
            cols.append(u.T[None, :, :] * az[:, None, :])
            drive.append(self.drive_out * (lp > 1e-6))
        J = np.concatenate(cols, axis=2)  # (P, 2, D)
        Wd = w[:, None] * np.concatenate(drive, axis=1)  # (P, D)
        Jw = (J * Wd[:, None, :]).reshape(-1, self.dof)
        M = Jw.T @ J.reshape(-1, self.dof)
        b = Jw.T @ r.reshape(-1)
        if b_in is not None:
            b[self.n_t : self.n_t + len(self.j_in)] = b_in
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
        th[self.j_in] = delta[self.n_t : self.n_t + len(self.j_in)]
        ph = np.zeros(n)
        ph[self.j_out] = delta[self.n_t + len(self.j_in) :]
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
        # accumulated turns: C_j = Q_j C_parent, depth after depth (one slice each)
        order, inv, levels = _fk_levels(h)
        Qb = Q[order]
        C = np.empty_like(Qb)
        C[0] = Qb[0]
        for a, b, par, _ in levels:
            np.matmul(Qb[a:b], C[par], out=C[a:b])
        C = C[inv]
        # new local rotation: W_p^T C_p^T C_j W_j (the root: C_0 W_0)
        new_world = C @ s.wr
        local = np.empty_like(s.local)
        local[0] = new_world[0]
        par = h.parents[1:]
        local[1:] = new_world[par].swapaxes(1, 2) @ new_world[1:]
        s.local = local
        root = s.wp[0]
        moved = Q[0] @ (root - piv[0]) + piv[0]
        moved[2] = root[2]  # the root's joint keeps its depth, as in the passes
        if self.n_t:
            moved[:2] += delta[:2]
        s.tr = s.tr + (moved - root)
        s.frames()
