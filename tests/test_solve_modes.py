"""Influence modes, root-outward order, joint limits, camera segment, robust weights."""

import numpy as np
import pytest
from solve_helpers import (
    anchored_problem,
    angle_diff,
    axis_angles,
    figure1,
    pose_from_directions,
    random_problem,
)

from fauna_usd import rotations as rot
from fauna_usd.anchoring import WORLD, make_anchors
from fauna_usd.errors import InputError
from fauna_usd.kinematics import forward_kinematics
from fauna_usd.solve import SolveOptions, fit_world_motion, solve_frame

PX = 0.005
FLAT = np.stack(
    [rot.from_euler_xyz([0, 0, 10]), rot.from_euler_xyz([0, 0, -20]), rot.from_euler_xyz([0, 0, 15])]
)


def turned(h, q, t, deg, shift=(0.0, 0.0)):
    """Pose with each segment's in-plane direction turned by ``deg`` (degrees)."""
    az, el = axis_angles(h, q, t)
    t2 = np.asarray(t, float) + np.append(shift, 0.0)
    return pose_from_directions(h, q, t2, az + np.cumsum(deg), el), t2


def only(seg, s):
    return np.isin(seg, s)


@pytest.mark.parametrize("mode", ["own", "chain", "distal"])
def test_influence_modes(mode):
    """Points only on c; b (and c with it) turns by 20 degrees. "own": b has no
    points and stays, c turns about its joint alone and cannot match; "chain" (b
    and c one super-segment) and "distal": b is turned by c's points, exactly."""
    h = figure1(influence=("own", mode, "own"))
    t1 = np.zeros(3)
    q2, t2 = turned(h, FLAT, t1, [0, 20, 0])
    seg, loc, pts, tgt = anchored_problem(h, FLAT, t1, q2, t2, designated="owner")
    keep = seg == 2
    r = solve_frame(h, FLAT, t1, seg[keep], loc[keep], tgt[keep], translate=False)
    a2, ar = axis_angles(h, q2, t2)[0], axis_angles(h, r.rotations, r.root_translation)[0]
    if mode == "own":
        np.testing.assert_allclose(r.rotations[1], FLAT[1], atol=1e-12)
        assert r.residuals.max() > 0.01
    else:
        assert abs(angle_diff(a2[1], ar[1])) < 1e-6 and abs(angle_diff(a2[2], ar[2])) < 1e-6
        assert r.residuals.max() < 1e-8


def test_chain_mode_ignores_points_outside_the_chain():
    """b in a super-segment of its own: c's points do not pull it (like "own")."""
    h = figure1(influence=("own", "chain", "own"), chains=("", "upper", "lower"))
    t1 = np.zeros(3)
    q2, t2 = turned(h, FLAT, t1, [0, 20, 0])
    seg, loc, pts, tgt = anchored_problem(h, FLAT, t1, q2, t2, designated="owner")
    keep = seg == 2
    r = solve_frame(h, FLAT, t1, seg[keep], loc[keep], tgt[keep], translate=False)
    np.testing.assert_allclose(r.rotations[1], FLAT[1], atol=1e-12)


def test_distal_root_turns_the_whole_body():
    h = figure1(influence=("distal", "own", "own"))
    t1 = np.zeros(3)
    q2, t2 = turned(h, FLAT, t1, [25, 0, 0])
    seg, loc, pts, tgt = anchored_problem(h, FLAT, t1, q2, t2, designated="owner")
    keep = seg == 2  # only the last segment's points
    r = solve_frame(h, FLAT, t1, seg[keep], loc[keep], tgt[keep], translate=False)
    np.testing.assert_allclose(np.degrees(rot.angle_between(r.rotations, q2)), 0, atol=1e-6)


def test_root_outward_order_recovers_a_chain_in_one_pass():
    """Translation first, then each segment parents first: a pure in-plane motion
    of a chain is exact after a single pass, since every segment is turned once its
    parent is in place. The same pass leaves-first would not be."""
    h = figure1()
    t1 = np.zeros(3)
    q2, t2 = turned(h, FLAT, t1, [15, -25, 20], shift=(0.07, -0.04))
    seg, loc, pts, tgt = anchored_problem(h, FLAT, t1, q2, t2, designated="owner")
    opts = SolveOptions(max_passes=1)
    r = solve_frame(h, FLAT, t1, seg, loc, tgt, translate=seg == 0, options=opts)
    assert r.passes == 1 and r.residuals.max() < 1e-9
    np.testing.assert_allclose(r.root_translation, t2, atol=1e-9)
    # Reference: the paper's updates by hand, leaves first, one pass: not exact.
    q, t = FLAT.copy(), t1.copy()
    for i in (2, 1, 0):
        wr, wp = forward_kinematics(h, q, t)
        m = seg == i
        A = (np.einsum("pij,pj->pi", wr[seg[m]], loc[m]) + wp[seg[m]])[:, :2] - wp[i, :2]
        P = tgt[m] - wp[i, :2]
        th = np.arctan2(A[:, 0] * P[:, 1] - A[:, 1] * P[:, 0], np.sum(A * P, 1))
        r2 = np.sum(A * A, 1)
        q[i] = rot.multiply(q[i], rot.from_axis_angle(wr[i].T @ [0, 0, 1], np.dot(r2, th) / r2.sum()))
    wr, wp = forward_kinematics(h, q, t)
    A = (np.einsum("pij,pj->pi", wr[seg], loc) + wp[seg])[:, :2]
    assert np.linalg.norm(A - tgt, axis=1).max() > 0.01


def test_translation_only_snake():
    h = figure1()
    t1 = np.zeros(3)
    q2, t2 = turned(h, FLAT, t1, [0, 0, 0], shift=(0.12, -0.3))
    seg, loc, pts, tgt = anchored_problem(h, FLAT, t1, q2, t2)
    r = solve_frame(h, FLAT, t1, seg, loc, tgt, translate=True, in_plane=False)
    np.testing.assert_allclose(r.root_translation, [0.12, -0.3, 0], atol=1e-12)
    np.testing.assert_allclose(r.rotations, FLAT, atol=1e-12)
    assert r.passes <= 2 and r.converged


def test_joint_limits_clamp():
    """b may turn at most 10 degrees about its Z (euler XYZ); asked for 30 it stops at 10."""
    lim_min = np.full((3, 3), -180.0)
    lim_max = np.full((3, 3), 180.0)
    lim_min[1, 2], lim_max[1, 2] = -30.0, -10.0  # b rests at -20
    h = figure1(limits_enabled=np.array([False, True, False]), limits_min=lim_min, limits_max=lim_max)
    t1 = np.zeros(3)
    q2, t2 = turned(h, FLAT, t1, [0, 30, 0])
    seg, loc, pts, tgt = anchored_problem(h, FLAT, t1, q2, t2, designated="owner")
    r = solve_frame(h, FLAT, t1, seg, loc, tgt, translate=False)
    e = rot.to_euler_xyz(r.rotations[1])
    assert abs(e[2] - (-10.0)) < 1e-6
    assert r.residuals[seg == 1].max() > 0.02  # b's points cannot be met, b being held
    free = solve_frame(h, FLAT, t1, seg, loc, tgt, translate=False, options=SolveOptions(joint_limits=False))
    assert abs(rot.to_euler_xyz(free.rotations[1])[2] - 10.0) < 1e-6
    assert free.residuals.max() < 1e-9


def _background(rng, n=12):
    return rng.uniform([-1.5, -1.1], [1.5, 1.1], (n, 2))


@pytest.mark.parametrize("pan, angle_deg", [((0.15, -0.05), 0.0), ((-0.08, 0.04), 4.0)])
def test_camera_segment(pan, angle_deg):
    """A camera pan (and roll): the world's motion is recovered from points anchored
    to the world and removed, so the model pose comes out in the world frame."""
    h = figure1()
    rng = np.random.default_rng(7)
    q1, t1, q2, t2 = random_problem(h, rng)
    seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2)
    bg = _background(rng)
    wr1, wp1 = forward_kinematics(h, q1, t1)
    wseg, wloc = make_anchors(h, wr1, wp1, bg, designated=np.full(len(bg), WORLD))
    ang = np.radians(angle_deg)
    c, s = np.cos(ang), np.sin(ang)

    def seen(xy):  # world moves by R(ang), then pan: what the plate shows
        return np.column_stack([c * xy[:, 0] - s * xy[:, 1], s * xy[:, 0] + c * xy[:, 1]]) + pan

    all_seg = np.concatenate([seg, wseg])
    all_loc = np.concatenate([loc, wloc])
    all_tgt = np.concatenate([seen(tgt), seen(bg)])
    r = solve_frame(h, q1, t1, all_seg, all_loc, all_tgt, translate=all_seg <= 0, out_of_plane=all_seg >= 0)
    np.testing.assert_allclose(r.world_translation, pan, atol=1e-9)
    assert abs(r.world_rotation - ang) < 1e-9
    a2, ar = axis_angles(h, q2, t2), axis_angles(h, r.rotations, r.root_translation)
    assert np.abs(angle_diff(a2[0], ar[0])).max() < 0.1 and np.abs(a2[1] - ar[1]).max() < 1.0
    np.testing.assert_allclose(r.root_translation[:2], t2[:2], atol=1e-6)
    assert r.residuals.max() < 0.05 * PX
    # Without the world segment the pan is absorbed into the model.
    m = all_seg >= 0
    naive = solve_frame(h, q1, t1, seg, loc, all_tgt[m], translate=seg == 0, out_of_plane=True)
    assert np.abs(naive.root_translation[:2] - t2[:2]).max() > 0.03


def test_world_motion_closed_form():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(20, 2))
    ang, t = 0.3, np.array([1.0, -2.0])
    p = a @ np.array([[np.cos(ang), np.sin(ang)], [-np.sin(ang), np.cos(ang)]]) + t
    tt, aa = fit_world_motion(a, p, np.ones(20))
    assert abs(aa - ang) < 1e-12
    np.testing.assert_allclose(tt, t, atol=1e-12)


@pytest.mark.parametrize("robust", ["tukey", "huber"])
def test_robust_weights_stop_a_wild_point(robust):
    """One contour point 28 cm (57 px) off on segment c."""
    h = figure1()
    rng = np.random.default_rng(2)
    q1, t1, q2, t2 = random_problem(h, rng)
    seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2, per_segment=8)
    wild = np.flatnonzero(seg == 2)[3]
    tgt = tgt.copy()
    tgt[wild] += [0.2, 0.2]
    kw = dict(translate=seg == 0, out_of_plane=True)
    plain = solve_frame(h, q1, t1, seg, loc, tgt, options=SolveOptions(robust=None), **kw)
    rob = solve_frame(h, q1, t1, seg, loc, tgt, options=SolveOptions(robust=robust), **kw)
    a2 = axis_angles(h, q2, t2)
    err = lambda r: np.abs(angle_diff(a2[0], axis_angles(h, r.rotations, r.root_translation)[0]))
    assert err(plain)[2] > 1.0  # dragged (1.6 degrees)
    limit = 0.05 if robust == "tukey" else 1.0  # Tukey rejects, Huber bounds the pull
    assert err(rob)[2] < limit
    assert rob.weights[wild] < 0.2 * np.median(rob.weights)
    # the residual of every point is reported: the wild one stands out
    assert rob.residuals[wild] > 0.2 and np.delete(rob.residuals, wild).max() < 0.02


def test_invisible_points_do_not_pull():
    h = figure1()
    rng = np.random.default_rng(4)
    q1, t1, q2, t2 = random_problem(h, rng)
    seg, loc, pts, tgt = anchored_problem(h, q1, t1, q2, t2)
    tgt = tgt.copy()
    hidden = np.zeros(len(seg), bool)
    hidden[[1, 8, 14]] = True
    tgt[hidden] += 0.3
    for w in (~hidden, (~hidden).astype(float)):
        r = solve_frame(
            h,
            q1,
            t1,
            seg,
            loc,
            tgt,
            translate=seg == 0,
            out_of_plane=True,
            weights=w,
            options=SolveOptions(robust=None),
        )
        assert r.residuals[~hidden].max() < 0.05 * PX
        assert np.all(r.residuals[hidden] > 0.2)
        assert np.all(r.weights[hidden] == 0)


def test_bad_inputs():
    h = figure1()
    q = np.tile(rot.IDENTITY, (3, 1))
    seg, loc, tgt = np.array([0, 1]), np.zeros((2, 3)), np.zeros((2, 2))
    with pytest.raises(InputError, match="rotations"):
        solve_frame(h, q[:2], np.zeros(3), seg, loc, tgt)
    with pytest.raises(InputError, match="anchor segment 5"):
        solve_frame(h, q, np.zeros(3), np.array([0, 5]), loc, tgt)
    with pytest.raises(InputError, match="targets_xy"):
        solve_frame(h, q, np.zeros(3), seg, loc, np.zeros((3, 2)))
    with pytest.raises(InputError, match="weights"):
        solve_frame(h, q, np.zeros(3), seg, loc, tgt, weights=[1, -1])
    with pytest.raises(InputError, match="translate"):
        solve_frame(h, q, np.zeros(3), seg, loc, tgt, translate=[True])
    with pytest.raises(InputError, match="robust"):
        SolveOptions(robust="cauchy")
    with pytest.raises(InputError, match="tolerance"):
        SolveOptions(tolerance=0)
    with pytest.raises(InputError, match="acceleration must be one of"):
        SolveOptions(acceleration="aitken")
    with pytest.raises(InputError, match="acceleration_memory"):
        SolveOptions(acceleration_memory=0)
