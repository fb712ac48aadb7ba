"""The pure rooms the tracker sequences: known answers on small hand-made inputs."""

import numpy as np
import pytest

from fauna_usd import rotations as rot
from fauna_usd.contours import polyline_normals
from fauna_usd.contours.carry import anchor_world, carry_with_model
from fauna_usd.kinematics import Hierarchy, forward_kinematics
from fauna_usd.prediction import KeyPoses, predict_pose
from fauna_usd.projection import ImagePlane
from fauna_usd.results import FrameResult, SnakeResult
from fauna_usd.solve import solve_snakes


def _chain():
    return Hierarchy(
        names=("root", "arm"),
        parents=np.array([-1, 0]),
        rest_offsets=np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        axes=np.array([[1.0, 0.0, 0.0]] * 2),
        lengths=np.ones(2),
    )


def test_polyline_normals_of_a_horizontal_line_point_down_the_image():
    n = polyline_normals(np.array([[0.0, 5.0], [1.0, 5.0], [3.0, 5.0]]))
    np.testing.assert_allclose(n, [[0.0, 1.0]] * 3)
    assert np.all(polyline_normals(np.array([[2.0, 2.0], [2.0, 2.0]])) == 0.0)


def test_anchor_world_puts_world_anchors_on_the_plate():
    wr, wp = forward_kinematics(_chain(), np.tile(rot.IDENTITY, (2, 1)), np.zeros(3))
    aw = anchor_world(
        wr, wp, np.array([1, -1]), np.array([[0.5, 0.0, 0.0], [2.0, 3.0, 9.0]]), plate_depth=-4.0
    )
    np.testing.assert_allclose(aw, [[1.5, 0.0, 0.0], [2.0, 3.0, -4.0]])


def test_carry_with_model_moves_points_with_their_anchors():
    h = _chain()
    plane = ImagePlane(100, 80, 0.1)
    ident = np.tile(rot.IDENTITY, (2, 1))
    prev = forward_kinematics(h, ident, np.zeros(3))
    pred = forward_kinematics(h, ident, np.array([0.2, 0.0, 0.0]))  # 2 px to the right
    pts = np.array([[40.0, 30.0], [45.0, 30.0]])
    anchors = (np.array([0, 1]), np.zeros((2, 3)))
    got = carry_with_model(pts, anchors, prev, pred, plane, plate_depth=0.0)
    np.testing.assert_allclose(got, pts + [2.0, 0.0])
    # With flow: across the (horizontal) snake the flow's motion, along it the model's.
    flow = pts + [5.0, 1.0]
    got = carry_with_model(pts, anchors, prev, pred, plane, plate_depth=0.0, flow_points=flow)
    np.testing.assert_allclose(got, pts + [2.0, 1.0])


def test_carry_with_model_takes_a_consistent_dense_flow_along_the_snake_too():
    """With the dense flow's forward-backward error the flow's motion along the snake counts
    by the same inverse-variance weight as across it (times ``along_weight``)."""
    from fauna_usd.contours.carry import flow_weight

    h = _chain()
    plane = ImagePlane(100, 80, 0.1)
    ident = np.tile(rot.IDENTITY, (2, 1))
    prev = forward_kinematics(h, ident, np.zeros(3))
    pred = forward_kinematics(h, ident, np.array([0.2, 0.0, 0.0]))  # anchors: 2 px to the right
    pts = np.array([[40.0, 30.0], [45.0, 30.0]])  # a horizontal snake
    anchors = (np.array([0, 1]), np.zeros((2, 3)))
    flow = pts + [5.0, 1.0]

    def carry(err, **kw):
        e = np.full(2, err)
        return carry_with_model(
            pts, anchors, prev, pred, plane, plate_depth=0.0, flow_points=flow, flow_error=e, **kw
        )

    np.testing.assert_allclose(
        carry(0.0), pts + [5.0 - 3.0 * (1 - flow_weight(0.0, 2.0)), 1.0 * flow_weight(0.0, 2.0)]
    )
    w = float(flow_weight(3.0, 2.0))  # an inconsistent flow: the anchors' motion mostly
    np.testing.assert_allclose(carry(3.0), pts + [2.0 + 3.0 * w, 1.0 * w])
    np.testing.assert_allclose(carry(np.inf), pts + [2.0, 0.0])  # flow lost: the anchors alone
    # along_weight 0: along the snake the anchors' motion alone (the across-only carry).
    np.testing.assert_allclose(carry(0.0, along_weight=0.0), pts + [2.0, 1.0 * flow_weight(0.0, 2.0)])
    np.testing.assert_allclose(
        carry(0.0, along_weight=0.5),
        pts + [2.0 + 3.0 * 0.5 * flow_weight(0.0, 2.0), 1.0 * flow_weight(0.0, 2.0)],
    )


def test_prediction_is_the_key_pose_without_a_previous_solve_and_holds_keys():
    h = _chain()
    q = rot.from_axis_angle([0, 0, 1], 0.3)
    keys = KeyPoses(h, {1: (np.array([1, 11]), np.stack([rot.IDENTITY, q]))}, None)
    _, r = predict_pose(keys, 6)
    np.testing.assert_allclose(r, keys.pose(6)[1])
    # A previous solve's correction (root turned) carries over; the keyed segment takes its key.
    turned = np.stack([rot.from_axis_angle([0, 0, 1], 0.1), keys.pose(10)[1][1]])
    _, r = predict_pose(keys, 11, (np.zeros(3), turned))
    np.testing.assert_allclose(r[1], q)
    np.testing.assert_allclose(r[0], turned[0], atol=1e-12)
    assert keys.pins(6) is None
    pins = keys.pins(11)
    assert pins.segments.tolist() == [1] and pins.root_translation is None


def test_solve_snakes_without_anchors_keeps_the_prediction():
    pose = (np.zeros(3), np.tile(rot.IDENTITY, (2, 1)))
    fit = solve_snakes(_chain(), pose, {}, {}, {}, {}, ImagePlane(10, 10, 1.0), plate_depth=0.0)
    assert fit.root_translation is pose[0] and fit.residuals == {} and fit.world is None


def test_frame_result_round_trips_through_solve_usda(tmp_path):
    """write_frame -> read_frame gives the record back, at float32 precision."""
    import contours_shot

    from fauna_usd.stage.solve_io import SolveWriter

    shot_dir = contours_shot.build_shot(tmp_path / "shot", n_frames=3)
    from fauna_usd.cli import snake as cli

    cli.main(["add", str(shot_dir), "--name", "a", "--frame", "1", "--points", "10,10 20,20 30,25"])
    shot = contours_shot.open_shot(shot_dir)
    writer = SolveWriter(shot, ["a"], snakes_only=True)
    pts = np.array([[10.25, 10.5], [20.0, 20.0], [30.0, 25.125]])
    writer.write_frame(
        2,
        FrameResult(
            snakes={"a": SnakeResult(pts, np.array([True, False, True]), np.array([0.5, 1.0, 0.25]))}
        ),
    )
    layer = shot.layer("solve")
    np.testing.assert_array_equal(np.array(layer.QueryTimeSample("/Shot/Snakes/a.fauna:points", 2.0)), pts)
    assert list(layer.QueryTimeSample("/Shot/Snakes/a.fauna:visible", 2.0)) == [True, False, True]
    assert writer.read_frame(2) is None  # snakes only: no solved pose
    with pytest.raises(Exception, match="not finite"):
        writer.write_frame(3, FrameResult(snakes={"a": SnakeResult(pts * np.nan)}))


def test_plan_restarts_at_the_earliest_changed_frame_and_says_why():
    from fauna_usd.incremental import VERSION, _encode, plan

    def record(user, keys, last_reset=10):
        return {
            "version": VERSION,
            "first": 1,
            "last": 10,
            "lastReset": last_reset,
            "global": {"the model": "m"},
            "frames": {"key poses": _encode(keys), "user points of snake a": _encode(user)},
        }

    old = {"complete": True, "inputs": record(list("uuuuuuuuuu"), list("kkkkkkkkkk"))}
    same = plan(old, record(list("uuuuuuuuuu"), list("kkkkkkkkkk")), options_changed=False, two_way=False)
    assert same.start is None and "no input changed" in same.reason
    p = plan(old, record(list("uuuuuvuuuu"), list("kkkkkkkjjj")), options_changed=False, two_way=False)
    assert (p.start, p.full, p.reason) == (6, False, "user points of snake a changed")
    assert plan(old, record(list("uuuuuvuuuu"), list("kkkkkkkkkk")), options_changed=True, two_way=False).full
    # Two-way: a change before the last reset + 2 reaches the blended backward pass.
    two = plan(old, record(list("uuuuuvuuuu"), list("kkkkkkkkkk")), options_changed=False, two_way=True)
    assert two.full and "backward pass from frame 10" in two.reason
    assert plan(
        {"complete": False, "inputs": old["inputs"]}, old["inputs"], options_changed=False, two_way=False
    ).full


def test_carry_with_model_weighs_the_flow_along_the_snake_by_the_image_structure():
    """``along_share`` r: the flow's variance along the snake is its variance across over r."""
    from fauna_usd.contours.carry import FLOW_FLOOR_PX

    h = _chain()
    plane = ImagePlane(100, 80, 0.1)
    ident = np.tile(rot.IDENTITY, (2, 1))
    prev = forward_kinematics(h, ident, np.zeros(3))
    pred = forward_kinematics(h, ident, np.array([0.2, 0.0, 0.0]))  # anchors: 2 px to the right
    pts = np.array([[40.0, 30.0], [45.0, 30.0]])
    anchors = (np.array([0, 1]), np.zeros((2, 3)))
    flow = pts + [5.0, 0.0]

    def along(share, err=0.0):
        got = carry_with_model(
            pts,
            anchors,
            prev,
            pred,
            plane,
            plate_depth=0.0,
            flow_points=flow,
            flow_error=np.full(2, err),
            along_share=np.full(2, share),
        )
        return got[0, 0] - pts[0, 0]

    assert along(0.0) == pytest.approx(2.0)  # an edge of even colour: the anchors' motion
    for r in (1.0, 0.25):
        wa = 4.0 / (4.0 + FLOW_FLOOR_PX**2 / r)
        assert along(r) == pytest.approx(5.0 * wa + 2.0 * (1 - wa))
    assert along(0.25) < along(1.0)


def test_along_share_is_small_on_a_straight_edge_and_large_at_a_corner():
    from fauna_usd.contours.dense import DenseFlow

    img = np.zeros((80, 80), np.uint8)
    img[20:60, 20:60] = 200  # a bright square: straight edges, corners
    flow = DenseFlow(img, img, [np.array([[10.0, 10.0], [70.0, 70.0]])])
    side = np.array([[20.0, 30.0], [20.0, 40.0], [20.0, 50.0]])  # down the left edge
    corner = np.array([[20.0, 28.0], [20.0, 20.0], [28.0, 20.0]])  # round the top-left corner
    assert flow.along_share(side)[1] < 0.05
    assert flow.along_share(corner)[1] > 0.5
    assert np.all((flow.along_share(corner) >= 0) & (flow.along_share(corner) <= 1))


def test_flow_along_outside_0_1_is_refused_naming_the_attribute():
    from fauna_usd.contours.params import SnakeParams
    from fauna_usd.errors import InputError

    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(InputError, match="fauna:flowAlong"):
            SnakeParams(flow_along=bad)
    assert SnakeParams().flow_along == 1.0
