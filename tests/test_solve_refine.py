"""The joint Levenberg-Marquardt refinement after the closed-form passes (SolveOptions.refine_*)."""

from __future__ import annotations

import numpy as np
import pytest
from solve_helpers import anchored_problem, angle_diff, axis_angles, human, random_problem

from fauna_usd import rotations as rot
from fauna_usd.errors import InputError
from fauna_usd.solve import KeyPrior, SolveOptions, solve_frame
from fauna_usd.solve._refine import _Problem, objective


def _problem(seed):
    """Human, every segment 30-45 degrees off the plate, turned in the plate by up to 40
    degrees (exact targets); the key prior is the start pose, weak (0.01 tip points)."""
    h, base = human()
    rng = np.random.default_rng(seed)
    q1, t1, q2, t2 = random_problem(h, rng, base=base, max_out=0.0, max_in=40.0)
    seg, loc, _, tgt = anchored_problem(h, q1, t1, q2, t2, designated="owner")
    return h, (q1, t1), (q2, t2), seg, loc, tgt, KeyPrior(q1, t1, weight=0.01)


def _direction_error(h, res, q2, t2):
    a2, _ = axis_angles(h, q2, t2)
    a, _ = axis_angles(h, res.rotations, res.root_translation)
    return np.abs(angle_diff(a, a2))


def test_jacobian_matches_finite_differences():
    h, base = human()
    rng = np.random.default_rng(3)
    n, p = len(h), 150
    seg, loc = rng.integers(0, n, p), rng.normal(size=(p, 3)) * 0.05
    tgt, w = rng.normal(size=(p, 2)), rng.uniform(0.5, 1.0, p)
    q = rot.normalize(base + rng.normal(size=base.shape) * 0.2)
    key = rot.to_matrix(q)  # at the key the prior rows' first-order Jacobian is exact
    pb = _Problem(h, seg, loc, tgt, w, (key, np.zeros(3), np.full(n, 2.0), 1.5))
    local, tr = rot.to_matrix(q), np.array([0.1, 0.0, 0.2])
    r, J = pb.residuals(local, tr, jac=True)
    eps, Jn = 1e-6, np.zeros_like(J)
    for k in range(J.shape[1]):
        x = np.zeros(J.shape[1])
        x[k] = eps
        Jn[:, k] = (pb.residuals(*pb.step(local, tr, x)) - r) / eps
    assert np.abs(Jn).max() > 0.5
    assert np.abs(J - Jn).max() < 1e-5


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_refinement_recovers_the_pose_the_passes_miss(seed):
    h, (q1, t1), (q2, t2), seg, loc, tgt, prior = _problem(seed)
    old = solve_frame(h, q1, t1, seg, loc, tgt, prior=prior)
    new = solve_frame(
        h, q1, t1, seg, loc, tgt, prior=prior, options=SolveOptions(refine_iterations=20, refine_twist=True)
    )
    e_old, e_new = _direction_error(h, old, q2, t2), _direction_error(h, new, q2, t2)
    assert e_old.mean() > 5.0  # the passes end far from the truth (the key twist moves children)
    assert e_new.mean() < 1.5 and e_new.max() < 5.0
    assert np.sqrt(np.mean(new.residuals**2)) < 0.25 * np.sqrt(np.mean(old.residuals**2))


@pytest.mark.parametrize("twist", [False, True])
def test_refinement_lowers_the_objective(twist):
    h, (q1, t1), _, seg, loc, tgt, prior = _problem(2)
    old = solve_frame(h, q1, t1, seg, loc, tgt, prior=prior)
    opts = SolveOptions(refine_iterations=20, refine_twist=twist)
    new = solve_frame(h, q1, t1, seg, loc, tgt, prior=prior, options=opts)
    pr = (rot.to_matrix(q1), np.asarray(t1, float), np.full(len(h), 0.01), 1.0)
    w = np.ones(len(seg))
    e_old = sum(objective(h, old.rotations, old.root_translation, seg, loc, tgt, w, pr))
    e_new = sum(objective(h, new.rotations, new.root_translation, seg, loc, tgt, w, pr))
    assert e_new < 0.5 * e_old


def test_refinement_keeps_an_exact_solution():
    h, (q1, t1), (q2, t2), seg, loc, tgt, _ = _problem(1)
    res = solve_frame(h, q1, t1, seg, loc, tgt, options=SolveOptions(refine_iterations=20))
    assert _direction_error(h, res, q2, t2).max() < 0.01
    assert np.max(res.residuals) < 1e-5


def test_refine_iterations_checked():
    with pytest.raises(InputError, match="refine_iterations"):
        SolveOptions(refine_iterations=-1)
