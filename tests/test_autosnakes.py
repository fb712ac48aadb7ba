"""Automatic snake placement: known silhouettes, occlusion, same places at other poses, CLI."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run_cli
from mocap_data import data_file

from fauna_usd import rotations as rot
from fauna_usd.autosnakes import (
    SnakePlan,
    default_segments,
    designated_anchors,
    edge_points,
    place_points,
    plan_snakes,
)
from fauna_usd.errors import InputError
from fauna_usd.kinematics import Anatomy, Hierarchy, Model, forward_kinematics, to_local
from fauna_usd.mocap import load_motion
from fauna_usd.occlusion import analytic_segment_image
from fauna_usd.projection import ImagePlane
from fauna_usd.stage.shot import Shot, anchors_path
from fauna_usd.stage.sparse import sparse_samples
from fauna_usd.synth import synth

PLANE = ImagePlane(200, 160, 0.01)


def two_limbs(front_z: float = 0.3) -> Model:
    """A vertical limb (segment 1, 1 m, radius 0.1 m) and a short blob (segment 2)
    that can be moved in front of it."""
    h = Hierarchy(
        names=("root", "limb", "blob"),
        parents=[-1, 0, 0],
        rest_offsets=[[0, -0.5, 0], [0, 0, 0], [0.0, 0.0, front_z]],
        axes=[[0, 1, 0]] * 3,
        lengths=[0.0, 1.0, 0.2],
    )
    a = Anatomy(
        segments=np.array([1, 2]),
        centers=np.array([[0, 0.5, 0], [0.15, 0.85, 0]]),
        radii=np.array([[0.1, 0.5, 0.1], [0.1, 0.12, 0.1]]),
        orientations=np.tile(rot.IDENTITY, (2, 1)),
        names=["limb_geo", "blob_geo"],
    )
    return Model("test", h, a)


def pose(model, limb_turn_deg=0.0, shift=(0.0, 0.0, 0.0)):
    q = np.tile(rot.IDENTITY, (len(model.hierarchy), 1))
    q[1] = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(limb_turn_deg))
    return forward_kinematics(model.hierarchy, q, np.array(shift))


def test_edge_points_on_the_analytic_silhouette():
    model = two_limbs()
    wr, wp = pose(model)
    plan = SnakePlan(1, 1, np.linspace(0.15, 0.85, 8))
    pts = edge_points(model, wr, wp, PLANE, plan)
    world = PLANE.pixels_to_world(pts)
    # Limb from y=-0.5 to 0.5 (pixels: up is -y, so +n points to -x ... either side is +-0.1 m).
    y = -0.5 + plan.fractions
    half = 0.1 * np.sqrt(1.0 - (y / 0.5) ** 2)
    np.testing.assert_allclose(np.abs(world[:, 0]), half, atol=0.3 * PLANE.units_per_pixel)
    np.testing.assert_allclose(world[:, 1], y, atol=1e-9)
    other = edge_points(model, wr, wp, PLANE, SnakePlan(1, -1, plan.fractions))
    np.testing.assert_allclose(
        PLANE.pixels_to_world(other)[:, 0], -world[:, 0], atol=0.5 * PLANE.units_per_pixel
    )


def test_plan_drops_points_hidden_by_a_segment_in_front():
    model = two_limbs(front_z=0.3)
    wr, wp = pose(model)
    seg = analytic_segment_image(model, wr, wp, PLANE)
    plans = plan_snakes(model, wr, wp, PLANE, seg, segments=["limb"], spacing=8.0)
    assert len(plans) == 1
    plan, pts = plans[0]
    world = PLANE.pixels_to_world(pts)
    # The blob (x 0.05..0.25, y 0.23..0.47 in front) hides the limb's +x edge at the top, so
    # the -x side, all visible, wins and keeps every point.
    assert (
        plan.side == -1
        and np.all(world[:, 0] < 0)
        and len(plan.fractions) == round(0.7 / PLANE.units_per_pixel / 8.0) + 1
    )
    # Behind the limb, the blob hides nothing: the +x side is as good, the tie goes to +1.
    back = two_limbs(front_z=-0.3)
    wr, wp = pose(back)
    plan_b, pts_b = plan_snakes(
        back, wr, wp, PLANE, analytic_segment_image(back, wr, wp, PLANE), segments=["limb"], spacing=8.0
    )[0]
    assert plan_b.side == 1 and len(plan_b.fractions) == round(0.7 / PLANE.units_per_pixel / 8.0) + 1
    # The +x side (side +1: the limb points up the image, n = +x) in front of the blob:
    # the points under the blob are dropped, the others kept.
    from fauna_usd.autosnakes import visible_on_edge

    wr, wp = pose(model)
    plus = SnakePlan(1, 1, plan.fractions)
    pp = edge_points(model, wr, wp, PLANE, plus)
    assert np.all(PLANE.pixels_to_world(pp)[:, 0] > 0)
    vis = visible_on_edge(seg, plus, pp, model, wr, wp, PLANE)
    xx, yy = PLANE.pixels_to_world(pp)[:, :2].T
    # The blob's left boundary in world (centre (0.15, 0.35), radii 0.1 x 0.12); points
    # more than 2 px inside it are hidden, points 2 px clear of it in y are visible.
    inside_y = np.clip(1.0 - ((yy - 0.35) / 0.12) ** 2, 0.0, None)
    blob_left = np.where(inside_y > 0, 0.15 - 0.1 * np.sqrt(inside_y), np.inf)
    hidden = blob_left < xx - 0.02
    clear = np.abs(yy - 0.35) > 0.12 + 0.02
    assert hidden.any() and clear.any()
    assert not vis[hidden].any() and vis[clear].all()


def test_same_places_at_another_pose_and_anchors():
    model = two_limbs(front_z=-0.3)
    wr, wp = pose(model)
    plan, pts = plan_snakes(
        model, wr, wp, PLANE, analytic_segment_image(model, wr, wp, PLANE), segments=["limb"]
    )[0]
    wr2, wp2 = pose(model, limb_turn_deg=35.0, shift=(0.2, 0.1, 0.0))
    pts2 = place_points(model, wr2, wp2, PLANE, plan)
    # In the limb's own frame the points are the same places (the limb is a solid of
    # revolution about its axis, so its silhouette is the same in its frame).
    loc1 = to_local(wr, wp, np.ones(len(pts), int), PLANE.pixels_to_world(pts))
    loc2 = to_local(wr2, wp2, np.ones(len(pts), int), PLANE.pixels_to_world(pts2))
    np.testing.assert_allclose(loc1[:, :2], loc2[:, :2], atol=0.5 * PLANE.units_per_pixel)
    anc = designated_anchors(model, wr, wp, PLANE, pts, 1)
    np.testing.assert_allclose(anc[:, 2], 0.0, atol=1e-12)  # Z of the limb's axis
    np.testing.assert_allclose(anc[:, :2], loc1[:, :2], atol=1e-9)


def test_default_segments_and_bad_input():
    motion = load_motion(data_file("cmu/05_02.amc"), data_file("cmu/05.asf"))
    from fauna_usd.mocap import model_from_motion

    model = model_from_motion(motion, name="m")
    names = [model.hierarchy.names[i] for i in default_segments(model)]
    for limb in ("lfemur", "rtibia", "lhumerus", "rradius"):
        assert limb in names
    assert "root" not in names and "lfingers" not in names
    wr, wp = pose(two_limbs())
    with pytest.raises(InputError, match="segment image"):
        plan_snakes(two_limbs(), wr, wp, PLANE, np.zeros((3, 3), int))
    with pytest.raises(InputError, match="unknown segment"):
        plan_snakes(two_limbs(), wr, wp, PLANE, np.zeros((160, 200), int), segments=["arm"])


def test_snake_auto_verb_on_a_keyed_shot(tmp_path):
    out = tmp_path / "s"
    synth(
        load_motion(data_file("cmu/01_01.bvh")),
        out,
        start=1,
        count=4,
        size=(160, 120),
        keys_every=3,
        snakes="none",
    )
    proc = run_cli(
        "snake-auto", out, "--frame", 2, "--segments", "LeftUpLeg,RightLeg,Hips", "--layer", "corrections"
    )
    assert proc.returncode == 0, proc.stderr
    shot = Shot.open(out)
    snakes = {p.GetName(): p for p in shot.snake_prims()}
    assert set(snakes) == {"LeftUpLeg", "RightLeg"}  # Hips has no length: no snake
    s = snakes["LeftUpLeg"]
    user = sparse_samples(s.GetAttribute("fauna:userPoints"))
    assert list(user) == [2.0]
    pts = np.array(user[2.0])
    assert len(pts) >= 3 and np.all((pts >= 0) & (pts <= [160, 120]))
    anchors = shot.stage.GetPrimAtPath(anchors_path(s.GetName()))
    assert list(sparse_samples(anchors.GetAttribute("fauna:segments"))[2.0]) == ["LeftUpLeg"] * len(pts)
    # Written to corrections only; setup untouched.
    assert "LeftUpLeg" in (out / "corrections.usda").read_text()
    assert "Snakes/LeftUpLeg" not in (out / "setup.usda").read_text()
    proc = run_cli("snake-auto", out, "--frame", 99)
    assert proc.returncode == 1 and "outside" in proc.stderr
