"""Anchoring contour points to segments (paper section 3.4)."""

import numpy as np
import pytest
from solve_helpers import figure1

from fauna_usd import rotations as rot
from fauna_usd.anchoring import NEAREST, WORLD, anchor_world, axis_segments, make_anchors
from fauna_usd.errors import InputError
from fauna_usd.kinematics import Hierarchy, forward_kinematics


def _tilted_pose(h):
    # a: along +X tilted 30 degrees toward the viewer; b turned 40 degrees in the plate.
    q = np.stack([rot.from_euler_xyz([0, -30, 0]), rot.from_euler_xyz([0, 30, 40]), rot.IDENTITY])
    return q, np.array([0.1, 0.2, 0.0])


def test_nearest_segment_and_z_of_the_nearest_axis_location():
    h = figure1()
    q, t = _tilted_pose(h)
    wr, wp = forward_kinematics(h, q, t)
    starts, ends = axis_segments(h, wr, wp)
    # Points just off each axis, at known fractions along it, on alternating sides.
    fr = np.array([0.2, 0.5, 0.8])
    pts, owner, zs = [], [], []
    for s in range(3):
        d = ends[s] - starts[s]
        perp = np.array([-d[1], d[0]]) / np.hypot(d[0], d[1])
        for k, f in enumerate(fr):
            pts.append(starts[s, :2] + f * d[:2] + (0.03 if k % 2 else -0.03) * perp)
            owner.append(s)
            zs.append(starts[s, 2] + f * d[2])
    pts = np.array(pts)
    seg, local = make_anchors(h, wr, wp, pts)
    np.testing.assert_array_equal(seg, owner)
    world = anchor_world(h, wr, wp, seg, local)
    # The anchor takes the point's X, Y and the Z of the nearest axis location.
    np.testing.assert_allclose(world[:, :2], pts, atol=1e-12)
    np.testing.assert_allclose(world[:, 2], zs, atol=1e-12)
    # It is stored in the segment frame: same as kinematics.to_local.
    expect = np.einsum("pji,pj->pi", wr[seg], world - wp[seg])
    np.testing.assert_allclose(local, expect, atol=1e-12)


def test_anchor_moves_with_its_segment():
    h = figure1()
    q, t = _tilted_pose(h)
    wr, wp = forward_kinematics(h, q, t)
    pts = np.array([[0.9, 0.35], [0.3, 0.15]])
    seg, local = make_anchors(h, wr, wp, pts)
    q2 = q.copy()
    q2[1] = rot.multiply(q[1], rot.from_axis_angle([0, 0, 1], 0.3))
    wr2, wp2 = forward_kinematics(h, q2, t + [0.05, 0, 0])
    moved = anchor_world(h, wr2, wp2, seg, local)
    expect = np.einsum("pij,pj->pi", wr2[seg], local) + wp2[seg]
    np.testing.assert_allclose(moved, expect)
    assert not np.allclose(moved[:, :2], pts)


def test_points_beyond_the_axis_end_clamp_to_it():
    h = figure1()
    q = np.tile(rot.IDENTITY, (3, 1))
    wr, wp = forward_kinematics(h, q, np.zeros(3))
    # Along +X the chain ends at x = 1.2; a point at x = 1.5 is nearest to c's tip.
    seg, local = make_anchors(h, wr, wp, np.array([[1.5, 0.1], [-0.2, 0.0]]))
    assert list(seg) == [2, 0]
    np.testing.assert_allclose(local[0], [1.5 - 0.9, 0.1, 0.0])


def test_designated_segments_and_world():
    h = figure1()
    q, t = _tilted_pose(h)
    wr, wp = forward_kinematics(h, q, t)
    pts = np.array([[0.3, 0.2], [0.3, 0.2], [2.0, -1.0], [0.3, 0.2]])
    seg, local = make_anchors(h, wr, wp, pts, designated=[2, WORLD, WORLD, NEAREST])
    assert list(seg) == [2, WORLD, WORLD, 0]
    np.testing.assert_allclose(local[1], [0.3, 0.2, 0.0])
    np.testing.assert_allclose(local[2], [2.0, -1.0, 0.0])
    world = anchor_world(h, wr, wp, seg, local, world_motion=((0.1, 0.0), np.pi / 2))
    np.testing.assert_allclose(world[2], [1.1, 2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(world[0, :2], pts[0], atol=1e-12)


def test_zero_length_segments_are_never_nearest():
    h = Hierarchy(
        names=("root", "tip"),
        parents=(-1, 0),
        rest_offsets=((0, 0, 0), (1, 0, 0)),
        axes=((1, 0, 0), (1, 0, 0)),
        lengths=(1.0, 0.0),
    )
    wr, wp = forward_kinematics(h, np.tile(rot.IDENTITY, (2, 1)), np.zeros(3))
    seg, _ = make_anchors(h, wr, wp, np.array([[1.0, 0.0], [1.2, 0.0]]))
    assert list(seg) == [0, 0]
    seg, local = make_anchors(h, wr, wp, np.array([[1.2, 0.0]]), designated=[1])
    assert list(seg) == [1]
    np.testing.assert_allclose(local[0], [0.2, 0.0, 0.0])


def test_bad_inputs():
    h = figure1()
    wr, wp = forward_kinematics(h, np.tile(rot.IDENTITY, (3, 1)), np.zeros(3))
    with pytest.raises(InputError, match="points_xy"):
        make_anchors(h, wr, wp, np.zeros((3, 3)))
    with pytest.raises(InputError, match="designated segment 7"):
        make_anchors(h, wr, wp, np.zeros((2, 2)), designated=[0, 7])
    with pytest.raises(InputError, match="entries"):
        make_anchors(h, wr, wp, np.zeros((2, 2)), designated=[0])
    with pytest.raises(InputError, match="frames"):
        make_anchors(h, wr[:2], wp, np.zeros((2, 2)))
