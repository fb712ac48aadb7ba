"""Exact and noisy recovery of known poses by the closed-form solver (paper 3.5).

A model at a known pose 1 is anchored there; the contour points are the
projections of the anchors under a known pose 2 (root shift, in-plane turns
up to 30 degrees, out-of-plane turns up to 20 degrees, every segment of the
chains); the solver, started at pose 1, must find pose 2. Angles compared
are those of each segment's world longitudinal axis: its direction in the
plate (in-plane) and its elevation out of it.
"""

import numpy as np
import pytest
from solve_helpers import anchored_problem, angle_diff, axis_angles, figure1, human, random_problem

from fauna_usd.projection import ImagePlane
from fauna_usd.solve import SolveOptions, solve_frame

#: 640 x 480 plate, 2.4 m high: 200 px a metre (a 1.8 m human is 360 px tall).
PLANE = ImagePlane(640, 480, 2.4 / 480)
PX = PLANE.units_per_pixel


def errors(h, q_true, t_true, result):
    a2 = axis_angles(h, q_true, t_true)
    ar = axis_angles(h, result.rotations, result.root_translation)
    return np.abs(angle_diff(a2[0], ar[0])), np.abs(a2[1] - ar[1])


def solve(h, q1, t1, seg, loc, tgt, oop=True, **kw):
    return solve_frame(h, q1, t1, seg, loc, tgt, translate=seg == 0, in_plane=True, out_of_plane=oop, **kw)


@pytest.mark.parametrize("seed", range(6))
def test_figure1_chain_exact(seed):
    h = figure1()
    rng = np.random.default_rng(seed)
    q1, t1, q2, t2 = random_problem(h, rng)
    seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2)  # nearest-segment anchoring
    r = solve(h, q1, t1, seg, loc, tgt)
    e_in, e_out = errors(h, q2, t2, r)
    assert r.converged
    assert e_in.max() < 0.1 and e_out.max() < 1.0
    assert r.residuals.max() < 0.05 * PX
    np.testing.assert_allclose(r.root_translation[:2], t2[:2], atol=0.05 * PX)


@pytest.mark.parametrize("influence, seed", [("own", s) for s in range(6)] + [(None, s) for s in range(8)])
def test_human_exact(influence, seed):
    """Every segment with its own points ("own"), and the built-in human (spine as an IK
    chain, influence None). In built-in seed 5 the chain overshoots in its first pass and
    carries the neck (which has its own out-of-plane points) through the plate; it must
    be brought back to its initial side, not left in the mirrored depth."""
    h, base = human(influence)
    rng = np.random.default_rng(seed)
    q1, t1, q2, t2 = random_problem(h, rng, base=base)
    seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2, designated="owner")
    r = solve(h, q1, t1, seg, loc, tgt)
    e_in, e_out = errors(h, q2, t2, r)
    assert r.converged
    assert e_in.max() < 0.1, e_in
    assert e_out.max() < 1.0, e_out
    assert r.residuals.max() < 0.05 * PX


def _noisy(h, base, seeds, oop):
    e_in, e_out, rms = [], [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        q1, t1, q2, t2 = random_problem(h, rng, base=base, max_out=20.0 if oop else 0.0)
        seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2, designated="owner")
        tgt = tgt + rng.normal(0.0, PX, tgt.shape)  # 1 px of noise, each coordinate
        r = solve(h, q1, t1, seg, loc, tgt, oop=oop)
        a, b = errors(h, q2, t2, r)
        e_in.append(a)
        e_out.append(b)
        rms.append(np.sqrt(np.mean(r.residuals**2)) / PX)
    return np.concatenate(e_in), np.concatenate(e_out), np.array(rms)


def test_noise_figure1():
    """1 px noise, 6 points a segment, segments 60-100 px long. Measured over 8
    seeds: in-plane median 1.0, 90th percentile 2.4 degrees; out-of-plane median
    1.0, 90th percentile 2.7 degrees."""
    e_in, e_out, rms = _noisy(figure1(), None, range(8), oop=True)
    assert np.all((rms > 0.8) & (rms < 2.0))  # about the noise (1.41 px for 2D noise)
    assert np.median(e_in) < 1.5 and np.percentile(e_in, 90) < 3.0
    assert np.median(e_out) < 1.5 and np.percentile(e_out, 90) < 3.5


def test_noise_human_in_plane():
    """1 px noise on the human (segments 20-90 px long, 6 points each), in-plane
    turns only. Measured over 8 seeds: median 0.9, 90th percentile 2.3 degrees."""
    h, base = human("own")
    e_in, e_out, rms = _noisy(h, base, range(8), oop=False)
    assert np.all((rms > 0.8) & (rms < 2.0))
    assert np.median(e_in) < 1.2 and np.percentile(e_in, 90) < 3.0
    assert e_out.max() < 1e-6  # nothing rotates out of the plate


def test_noise_human_out_of_plane():
    """1 px noise, in- and out-of-plane turns: out-of-plane angles are weak on
    short segments (paper section 5). Measured over 8 seeds: in-plane median 1.1,
    90th percentile 3.7; out-of-plane median 1.8, 90th percentile 6.8 degrees.
    In one seed of eight a short segment is left in a wrong local minimum (rms
    residual 2.6 px instead of 1.4-1.9)."""
    h, base = human("own")
    e_in, e_out, rms = _noisy(h, base, range(8), oop=True)
    assert np.median(rms) < 2.0 and np.sum(rms > 2.2) <= 1
    assert np.median(e_in) < 1.5 and np.percentile(e_in, 90) < 5.0
    assert np.median(e_out) < 2.5 and np.percentile(e_out, 90) < 9.0


def test_paper_pivot_converges_slower():
    """The root turning about its own joint (the paper) while it also translates:
    the paper's plain passes converge linearly; the centroid pivot (default)
    recovers the same pose at once; Anderson acceleration (default) makes the
    paper's pivot converge in a fraction of the plain passes, to the same pose."""
    h = figure1()
    rng = np.random.default_rng(3)
    q1, t1, q2, t2 = random_problem(h, rng, max_out=0.0)
    seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2)
    plain = dict(acceleration=None, max_passes=400)
    fast = solve(h, q1, t1, seg, loc, tgt, oop=False, options=SolveOptions(**plain))
    slow = solve(h, q1, t1, seg, loc, tgt, oop=False, options=SolveOptions(root_pivot="origin", **plain))
    assert fast.passes <= 3 and fast.residuals.max() < 1e-9
    assert slow.passes > 10 * fast.passes
    assert slow.residuals.max() < 0.05 * PX
    acc = solve(
        h, q1, t1, seg, loc, tgt, oop=False, options=SolveOptions(root_pivot="origin", max_passes=400)
    )
    assert acc.converged and acc.passes < slow.passes / 3
    assert acc.residuals.max() < 0.05 * PX
    np.testing.assert_allclose(acc.root_translation, slow.root_translation, atol=1e-4)
