"""Running the passes to convergence: plain, Anderson-accelerated or with Newton steps.

Every pass is the paper's (3.5); acceleration only chooses the pose the next
pass starts from, and the converged and returned poses are always a plain
pass's result (:attr:`fauna_usd.solve.SolveOptions.acceleration`).
"""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ._model import _ModelSolver
from ._newton import _NewtonStep

#: Anderson safeguard: the history restarts when a pass's residual (the change it
#: made to the pose parameters, world units) grows over the last pass's.
_SAFEGUARD_GROWTH = 1.0
#: Anderson trust region: an extrapolation moves the pose at most this many
#: times as far as the plain pass it starts from.
_TRUST = 10.0
#: Largest turn (radians) of one Newton step; a longer step is scaled down.
_NEWTON_MAX_TURN = 0.3
#: Factor on that limit after the first step that had to be undone.
_NEWTON_SHRINK = 0.25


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


def _solve_model(h, q, tr, seg, loc, tgt, f_t, f_in, f_out, w_user, options, tol, rkw, prior=None):
    """Passes of section 3.5 on the model's points until no anchor moves by more than ``tol``.

    Parameters
    ----------
    h, q, tr, seg, loc, tgt, f_t, f_in, f_out, w_user, options, rkw, prior
        As for :class:`_ModelSolver`.
    tol : float
        Convergence threshold, world units (largest anchor displacement of a pass).

    Returns
    -------
    rotations : ndarray, shape (N, 4)
        Joint rotations (x, y, z, w), normalised.
    root_translation : ndarray, shape (3,)
    weights : ndarray, shape (P,)
        Effective weights of the last pass (0 for all when no point pulls).
    passes : int
    converged : bool

    Notes
    -----
    ``options.acceleration`` picks the driver: :func:`_solve_newton`
    ("newton", or "auto" where some influence is not "own") or
    :func:`_solve_passes` ("anderson", "auto" where every influence is
    "own", or None for plain passes). Without pulling points the pose is
    returned as given, after 0 passes.
    """
    if not np.any(w_user > 0):
        return q, np.array(tr, float), np.zeros(len(seg)), 0, True
    s = _ModelSolver(h, q, tr, seg, loc, tgt, f_t, f_in, f_out, w_user, options, rkw, prior)
    mode = options.acceleration
    if mode == "auto":
        mode = "anderson" if prior is not None or all(i == "own" for i in h.influence) else "newton"
    if mode == "newton":
        return _solve_newton(s, _NewtonStep(s), options, tol)
    return _solve_passes(s, options, tol, accel=mode == "anderson")


def _solve_passes(s: _ModelSolver, options, tol, *, accel: bool, passes: int = 0, w=None):
    """Plain or Anderson-accelerated passes from the solver's current state.

    With ``accel``, between passes the pose (:meth:`_ModelSolver.params`) is
    extrapolated from the last ``options.acceleration_memory`` passes
    (:func:`_anderson_step`), at most ``_TRUST`` times as far as the pass
    moved it. Safeguard: when a pass changes the pose more than the pass
    before it did, the history is dropped and the solve goes on from that
    pass's (plain) result. The converged and returned poses are a plain
    pass's result. ``passes`` of ``options.max_passes`` are already spent
    and ``w`` are the last pass's weights (default: the caller's). Returns
    as :func:`_solve_model`.
    """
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
        del xs[: -(memory + 1)], fs[: -(memory + 1)]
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


def _solve_newton(s: _ModelSolver, newton: _NewtonStep, options, tol):
    """Passes with a Newton step (:class:`_NewtonStep`) after each one.

    A step turns no segment by more than ``_NEWTON_MAX_TURN`` (a longer one
    is scaled down). Safeguard: when the pass after a Newton step moves the
    anchors more than the pass before it did, the step is undone (the pose
    goes back to that earlier pass's result, clamp flags included) and the
    steps after it may turn at most ``_NEWTON_SHRINK`` times as far as it
    did. After a second undone step, and where no step can be solved for
    (every degree of freedom held or undriven, a singular system), the solve
    goes on with Anderson-accelerated passes (:func:`_solve_passes`); why
    this rule: design notes, "Newton safeguard". The converged and returned
    poses are a plain pass's result. Returns as :func:`_solve_model`.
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
        turns = np.abs(delta[newton.n_t :])
        big = float(turns.max()) if len(turns) else 0.0
        if big > limit:
            delta = delta * (limit / big)
        if passes % 8 == 0:
            s.refresh()
        before = (s.local.copy(), s.tr.copy(), step, w, s.clamped.copy(), min(big, limit))
        newton.apply(s, w, delta)
    s.finish()
    return rot.normalize(rot.from_matrix(s.local)), s.tr, w, passes, converged
