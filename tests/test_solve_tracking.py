"""The closed-form solver over a tracked sequence, and its acceleration (paper 3.5).

Each frame starts from the previous frame's solution, as the tracker does;
contour points are the projections of the anchors under a known moving pose
plus 1 px of noise (the benchmark's tracking setting,
``benchmarks/solver_vs_least_squares.py``).
"""

import numpy as np
import pytest
from solve_helpers import (
    anchored_problem,
    angle_diff,
    axis_angles,
    direction_gap,
    human,
    random_problem,
    tracking_sequence,
)

from fauna_usd.solve import SolveOptions, robust_weights, solve_frame
from fauna_usd.solve._robust import _GroupedScale

PX = 2.4 / 480  # 640 x 480 plate, 2.4 m high


def track(h, base, frames, **kw):
    """Errors (degrees) per frame and segment: in-plane, out-of-plane, and the
    solved and true elevations."""
    seg, loc, q, t, seq = tracking_sequence(h, np.random.default_rng(11), frames, base=base, noise=PX)
    e_in, e_out, el_true, el_got = [], [], [], []
    for q_true, t_true, tgt in seq:
        r = solve_frame(h, q, t, seg, loc, tgt, translate=seg == 0, out_of_plane=True, **kw)
        q, t = r.rotations, r.root_translation
        a2, ar = axis_angles(h, q_true, t_true), axis_angles(h, q, t)
        e_in.append(np.abs(angle_diff(a2[0], ar[0])))
        e_out.append(np.abs(a2[1] - ar[1]))
        el_true.append(a2[1])
        el_got.append(ar[1])
    return np.array(e_in), np.array(e_out), np.array(el_true), np.array(el_got)


@pytest.mark.parametrize("influence", ["own", None])
def test_tracking_with_out_of_plane_stays_on_its_side(influence):
    """30 frames, every segment 15-60 degrees out of the plate. No segment may end on
    the mirrored side of the plate (before: the neck, chest and a clavicle did, with
    out-of-plane errors up to 126 degrees and in-plane half turns, 178 degrees).
    Measured: in-plane p90 8.2 / 8.9, max 49 / 34 degrees; out-of-plane p90
    17.6 / 17.6, max 58 / 52 degrees (own / built-in influence; least_squares over
    the same residuals: in-plane p90 2.7, max 7.9; out-of-plane p90 4.7, max 21)."""
    h, base = human(influence)
    e_in, e_out, el_true, el_got = track(h, base, 30)
    assert np.all(np.sign(el_got) == np.sign(el_true))
    assert np.percentile(e_in, 90) < 10.0 and e_in.max() < 60.0
    assert np.percentile(e_out, 90) < 20.0 and e_out.max() < 65.0


def test_segment_does_not_settle_in_the_plate():
    """First frame of the tracking sequence, built-in influence: the neck (true
    elevation 33 degrees) is pulled towards the plate in the first passes, while
    the spine below it is still off. It used to end in the plate (elevation 0.00005
    degrees, where the paper's error is even in the elevation and the first-order
    step is zero); the exact minimum over its side brings it back (24 degrees)."""
    h, base = human()
    neck = h.index("neck")
    e_in, e_out, el_true, el_got = track(h, base, 1)
    assert el_true[0, neck] > 30.0
    assert el_got[0, neck] > 15.0 and e_out[0, neck] < 15.0


@pytest.mark.parametrize("acceleration", ["anderson", "newton"])
@pytest.mark.parametrize("influence", ["own", None])
def test_acceleration_reaches_the_plain_passes_fixed_point(influence, acceleration):
    """Anderson and Newton acceleration change how fast the passes get there, not
    where: the same pose as the paper's plain passes, in fewer passes (noisy
    recovery problems, robust weights on)."""
    h, base = human(influence)
    n_plain, n_acc = 0, 0
    for seed in range(3):
        rng = np.random.default_rng(seed)
        q1, t1, q2, t2 = random_problem(h, rng, base=base)
        seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2, designated="owner")
        tgt = tgt + rng.normal(0.0, PX, tgt.shape)
        kw = dict(translate=seg == 0, out_of_plane=True)
        plain = solve_frame(
            h, q1, t1, seg, loc, tgt, **kw, options=SolveOptions(acceleration=None, max_passes=1000)
        )
        acc = solve_frame(h, q1, t1, seg, loc, tgt, **kw, options=SolveOptions(acceleration=acceleration))
        assert plain.converged and acc.converged
        gap_in, gap_out = direction_gap(h, plain, acc)
        assert gap_in < 0.01 and gap_out < 0.01
        # the plain passes stop within about tolerance / (1 - rate) of the fixed point
        np.testing.assert_allclose(acc.residuals, plain.residuals, atol=0.01 * PX)
        n_plain += plain.passes
        n_acc += acc.passes
    # With "own" influence a pass already nearly solves the root-outward system and
    # Newton steps cost passes (measured 25 against 23): "auto" uses Anderson there.
    if not (influence == "own" and acceleration == "newton"):
        assert n_acc < n_plain


def test_newton_reaches_the_distal_fixed_point_in_few_passes():
    """Distal influence (every segment pulled by all points at or below it), a
    tracked frame: the passes with Newton steps ("auto" picks them for it) stop
    after a few passes where the plain passes arrive after thousands (measured:
    6 passes; plain passes 538 to a 0.001 px step, still 0.47 degrees away, and
    3773 to a 1e-5 px step, 0.003 degrees away)."""
    h, base = human("distal")
    seg, loc, q, t, seq = tracking_sequence(h, np.random.default_rng(11), 1, base=base, noise=PX)
    tgt = seq[0][2]
    kw = dict(translate=seg == 0, out_of_plane=True)
    plain = solve_frame(
        h,
        q,
        t,
        seg,
        loc,
        tgt,
        **kw,
        options=SolveOptions(acceleration=None, max_passes=6000, tolerance=1e-5 * PX),
    )
    fast = solve_frame(h, q, t, seg, loc, tgt, **kw, options=SolveOptions(tolerance=1e-3 * PX))
    assert plain.converged and fast.converged
    assert fast.passes <= 12 and plain.passes > 1000
    gap_in, gap_out = direction_gap(h, plain, fast)
    assert gap_in < 0.02 and gap_out < 0.02
    np.testing.assert_allclose(fast.residuals, plain.residuals, atol=0.005 * PX)


@pytest.mark.parametrize("seed", [5, 19])
def test_newton_step_that_makes_things_worse_is_undone(seed):
    """Large-motion recovery with "chain" influence (1 px noise) where Newton steps
    overshoot: the pass after one moves the anchors more than the pass before. The
    step is undone, the next ones are shorter, Anderson passes take over after a
    second undone step, and the solve reaches the plain passes' fixed point
    (measured: 100 / 87 passes to a 1e-5 px step, 0.0002 / 0.0005 degrees from it;
    plain passes 903 / 694. Before, Newton was only switched off, the overshoot
    kept: 400 passes unconverged, 0.14 / 0.08 degrees away)."""
    h, base = human("chain")
    rng = np.random.default_rng(100 + seed)
    q1, t1, q2, t2 = random_problem(h, rng, base=base)
    seg, loc, _, tgt = anchored_problem(h, q1, t1, q2, t2, designated="owner")
    tgt = tgt + rng.normal(0.0, PX, tgt.shape)
    kw = dict(translate=seg == 0, out_of_plane=True)
    plain = solve_frame(
        h,
        q1,
        t1,
        seg,
        loc,
        tgt,
        **kw,
        options=SolveOptions(acceleration=None, tolerance=1e-5 * PX, max_passes=5000),
    )
    newton = solve_frame(
        h,
        q1,
        t1,
        seg,
        loc,
        tgt,
        **kw,
        options=SolveOptions(acceleration="newton", tolerance=1e-5 * PX, max_passes=400),
    )
    assert plain.converged and newton.converged
    assert newton.passes < plain.passes / 4
    gap_in, gap_out = direction_gap(h, plain, newton)
    assert gap_in < 0.005 and gap_out < 0.005


def test_newton_leaves_out_segments_no_point_pulls():
    """A hand with three contour points, all 40 px off (a snake latched onto another
    edge): the robust weights drop all three, so nothing drives the hand's turns.
    Those are left out of the Newton system (before, the singular system switched
    Newton off: 55 passes), and the solve is the one with the three points weighted
    0 by the user."""
    h, base = human("distal")
    seg, loc, q, t, seq = tracking_sequence(h, np.random.default_rng(11), 1, base=base, noise=PX)
    tgt = seq[0][2].copy()
    hand = np.flatnonzero(seg == h.index("handL"))
    keep = np.ones(len(seg), bool)
    keep[hand[3:]] = False
    seg, loc, tgt = seg[keep], loc[keep], tgt[keep]
    wild = seg == h.index("handL")
    tgt[wild] += 40 * PX
    kw = dict(translate=seg == 0, out_of_plane=True)
    opts = SolveOptions(acceleration="newton", tolerance=0.01 * PX)
    r = solve_frame(h, q, t, seg, loc, tgt, **kw, options=opts)
    assert r.converged and r.passes <= 10
    assert np.all(r.weights[wild] == 0.0)
    ref = solve_frame(h, q, t, seg, loc, tgt, **kw, weights=(~wild).astype(float), options=opts)
    gap_in, gap_out = direction_gap(h, r, ref)
    assert gap_in < 0.05 and gap_out < 0.05


@pytest.mark.parametrize("seed", [2, 3])
def test_newton_holds_segments_at_their_joint_limits(seed):
    """Distal influence, a tracked frame, every joint below the root boxed to +-1
    degree (Euler XYZ) about its start: a dozen segments end at a limit. Segments
    the last pass clamped are held in the Newton step (before, the step kept
    pushing them past their limits: up to 49 passes, 100 unconverged on another
    frame); the solve stays inside the limits and converges at the plain passes'
    fixed point in under half their passes (measured: 20 / 15 passes, plain 82 /
    75, Anderson 21 / 12)."""
    import dataclasses

    from fauna_usd import rotations as rot

    h0, base = human("distal")
    seg, loc, q, t, seq = tracking_sequence(h0, np.random.default_rng(seed), 1, base=base, noise=PX)
    tgt = seq[0][2]
    e0 = rot.to_euler_xyz(rot.normalize(q))
    lim = np.ones(len(h0), bool)
    lim[0] = False
    h = dataclasses.replace(h0, limits_enabled=lim, limits_min=e0 - 1.0, limits_max=e0 + 1.0, _index=None)
    kw = dict(translate=seg == 0, out_of_plane=True)
    plain = solve_frame(
        h,
        q,
        t,
        seg,
        loc,
        tgt,
        **kw,
        options=SolveOptions(acceleration=None, max_passes=2000, tolerance=1e-5 * PX),
    )
    newton = solve_frame(
        h, q, t, seg, loc, tgt, **kw, options=SolveOptions(acceleration="newton", tolerance=0.01 * PX)
    )
    assert plain.converged and newton.converged
    e = rot.to_euler_xyz(newton.rotations)
    assert np.all(e[1:] >= e0[1:] - 1.0 - 1e-3) and np.all(e[1:] <= e0[1:] + 1.0 + 1e-3)
    at_limit = np.any(np.abs(np.abs(e[1:] - e0[1:]) - 1.0) < 1e-3, axis=1)
    assert at_limit.sum() >= 8
    assert newton.passes < plain.passes / 2
    gap_in, gap_out = direction_gap(h, plain, newton)
    assert gap_in < 0.15 and gap_out < 0.15


def test_grouped_scale_matches_robust_weights():
    """The solver's per-pass robust weights (index tables built once) are those of
    :func:`robust_weights`: groups of 1 to 9 points, some under ``min_points``,
    hidden points left out of the scale."""
    rng = np.random.default_rng(5)
    groups = np.repeat(np.arange(9), np.arange(1, 10))
    rng.shuffle(groups)
    active = rng.uniform(size=len(groups)) > 0.2
    scale = _GroupedScale(groups, active, 4)
    for mode in ("tukey", "huber"):
        for _ in range(5):
            size = rng.choice([0.01, 1.0, 5.0], len(groups))
            r = np.abs(rng.normal(0.0, 1.0, len(groups))) * size
            ref = robust_weights(r, groups, mode=mode, min_scale=0.05, min_points=4, active=active)
            got = scale.weights(r, mode=mode, k=None, min_scale=0.05)
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
