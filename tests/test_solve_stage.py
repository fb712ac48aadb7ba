"""USD side of the solver room: key poses and anchors on real shot stages, and the
``key`` / ``anchor`` verbs run as a user would."""

import numpy as np
import pytest
from conftest import run_cli, write_plates
from pxr import Sdf

from fauna_usd import rotations as rot
from fauna_usd.anchoring import WORLD, anchor_world, make_anchors
from fauna_usd.errors import InputError, StageError
from fauna_usd.export.bvh import export_bvh
from fauna_usd.ingest import ingest
from fauna_usd.kinematics import forward_kinematics
from fauna_usd.solve import solve_frame
from fauna_usd.stage import anchors as AN
from fauna_usd.stage import keys as K
from fauna_usd.stage.model_io import quatf
from fauna_usd.stage.shot import Shot


def reopen(shot_dir) -> Shot:
    """The shot as on disk now (a subprocess may have written its layers)."""
    shot = Shot.open(shot_dir)
    for layer in shot.stage.GetUsedLayers():
        layer.Reload()
    return Shot.open(shot_dir)


@pytest.fixture
def shot_dir(tmp_path):
    write_plates(tmp_path / "plates", 6, size=(160, 120))
    return ingest(tmp_path / "plates", tmp_path / "shot", model="human", units_per_pixel=0.04)


def test_keys_merge_across_layers(shot_dir):
    shot = Shot.open(shot_dir)
    paths, h = shot.segment_paths, shot.model.hierarchy
    arm = h.index("upperArmL")
    q1 = rot.from_euler_xyz([0, 0, 30])
    q5 = rot.from_euler_xyz([0, 0, -40])
    K.write_key(
        shot.layer("setup"), paths, 1, rotations={arm: q1}, root_translate=h.rest_offsets[0] + [0.1, 0, 0]
    )
    K.write_key(
        shot.layer("setup"), paths, 5, rotations={arm: q5}, root_translate=h.rest_offsets[0] + [0.5, 0, 0]
    )
    # A one-frame correction: overrides frame 5, hides nothing of setup.
    q5c = rot.from_euler_xyz([0, 0, -60])
    K.write_key(shot.layer("corrections"), paths, 5, rotations={arm: q5c})
    K.write_key(shot.layer("corrections"), paths, 3, rotations={h.index("head"): q1})
    shot.save("setup")
    shot.save("corrections")
    shot = Shot.open(shot_dir)  # from disk
    rk, tk = K.read_key_poses(shot.stage, shot.segment_paths)
    assert sorted(rk) == sorted([arm, h.index("head")])
    np.testing.assert_array_equal(rk[arm][0], [1, 5])
    assert rot.angle_between(rk[arm][1][1], q5c) < 1e-6
    assert rot.angle_between(rk[arm][1][0], q1) < 1e-6
    # Interpolation: halfway between the keys, slerp; the root curve is relative to rest.
    t, r = K.key_pose(h, rk, tk, 3)
    assert rot.angle_between(r[arm], rot.slerp(q1, q5c, 0.5)) < 1e-6
    np.testing.assert_allclose(t, [0.3, 0, 0], atol=1e-6)
    t1, _ = K.key_pose(h, rk, tk, 1)
    np.testing.assert_allclose(t1, [0.1, 0, 0], atol=1e-6)


def test_anchors_round_trip_and_hold(shot_dir):
    shot = Shot.open(shot_dir)
    h = shot.model.hierarchy
    wr, wp = forward_kinematics(h, *h.rest_pose()[::-1])
    pts = np.array([[0.3, 1.45], [-0.3, 1.46], [0.1, 0.6], [1.3, -0.2]])
    segs, local = make_anchors(h, wr, wp, pts, designated=[-2, -2, -2, WORLD])
    AN.write_anchors(shot.layer("setup"), "s1", 2, segs, local, h.names)
    # re-anchored at frame 4 in corrections: frame 2 must survive
    AN.write_anchors(shot.layer("corrections"), "s1", 4, segs[:2], local[:2] * 0.5, h.names)
    shot.save("setup")
    shot.save("corrections")
    shot = Shot.open(shot_dir)
    layer_text = shot.layer("setup").ExportToString()
    assert 'def FaunaAnchors "s1"' in layer_text and '"world"' in layer_text
    index = {n: i for i, n in enumerate(h.names)}
    prim = shot.stage.GetPrimAtPath("/Shot/Anchors/s1")
    assert prim.GetTypeName() == "FaunaAnchors"
    assert prim.GetRelationship("fauna:snake").GetTargets() == [Sdf.Path("/Shot/Snakes/s1")]
    frames = AN.read_anchor_frames(shot.stage, "s1", index)
    assert sorted(frames) == [2, 4]
    np.testing.assert_array_equal(frames[2][0], segs)
    np.testing.assert_allclose(frames[2][1], local, atol=1e-6)
    assert AN.held_anchors(frames, 1) is None
    assert AN.held_anchors(frames, 3)[0] == 2 and AN.held_anchors(frames, 6)[0] == 4
    assert [h.names[s] for s in segs[:3]] == ["upperArmL", "upperArmR", "thighL"]
    back = anchor_world(h, wr, wp, frames[2][0], frames[2][1])
    np.testing.assert_allclose(back[:, :2], pts, atol=1e-6)


def test_unknown_anchor_segment_is_reported(shot_dir):
    shot = Shot.open(shot_dir)
    h = shot.model.hierarchy
    AN.write_anchors(shot.layer("setup"), "s1", 1, np.array([0]), np.zeros((1, 3)), ["tail"])
    with pytest.raises(StageError, match="unknown segment 'tail'"):
        AN.read_anchor_frames(shot.stage, "s1", {n: i for i, n in enumerate(h.names)})
    with pytest.raises(InputError):
        AN.write_anchors(shot.layer("setup"), "s1", 1, np.array([3]), np.zeros((1, 3)), ["a"])


def test_cli_key_segment_root_whole_and_list(shot_dir):
    run_cli("key", shot_dir, "--frame", 2, "--segment", "upperArmL", "--rotate", "0,0,45", check=True)
    run_cli("key", shot_dir, "--frame", 2, "--translate", "0.2,1.0,0", check=True)
    run_cli(
        "key",
        shot_dir,
        "--frame",
        4,
        "--segment",
        "upperArmL",
        "--rotate",
        "0,0,-45",
        "--layer",
        "corrections",
        check=True,
    )
    run_cli("key", shot_dir, "--frame", 6, check=True)  # whole pose shown at 6 (the keys)
    shot = Shot.open(shot_dir)
    h = shot.model.hierarchy
    rk, tk = K.read_key_poses(shot.stage, shot.segment_paths)
    arm = h.index("upperArmL")
    np.testing.assert_array_equal(rk[arm][0], [2, 4, 6])
    np.testing.assert_allclose(rot.to_euler_xyz(rk[arm][1][0]), [0, 0, 45], atol=1e-4)
    np.testing.assert_allclose(rot.to_euler_xyz(rk[arm][1][2]), [0, 0, -45], atol=1e-4)
    assert len(rk) == len(h)  # the whole-pose key touched every segment
    np.testing.assert_allclose(tk[1][0], [0.2, 1.0, 0.0], atol=1e-6)
    out = run_cli("key", shot_dir, "--list", check=True).stdout
    assert "upperArmL" in out and "2:(0.0,0.0,45.0)" in out
    bad = run_cli("key", shot_dir, "--frame", 2, "--segment", "wing", "--rotate", "0,0,1")
    assert bad.returncode == 1 and "unknown segment 'wing'" in bad.stderr
    bad = run_cli("key", shot_dir, "--frame", 99, "--translate", "0,0,0")
    assert bad.returncode == 1 and "outside" in bad.stderr


def test_cli_key_from_bvh(shot_dir, tmp_path):
    shot = Shot.open(shot_dir)
    model = shot.model
    h = model.hierarchy
    rng = np.random.default_rng(3)
    rots = rot.from_euler_xyz(rng.uniform(-40, 40, (3, len(h), 3)))
    trans = h.rest_offsets[0] + rng.uniform(-0.3, 0.3, (3, 3))
    bvh = tmp_path / "pose.bvh"
    export_bvh(model, trans, rots, bvh, fps=24.0, scale=100.0)  # centimetres in the file
    run_cli("key", shot_dir, "--frame", 3, "--from-bvh", bvh, "--bvh-frame", 1, check=True)
    shot = reopen(shot_dir)
    rk, tk = K.read_key_poses(shot.stage, shot.segment_paths)
    assert sorted(rk) == list(range(len(h)))
    got = np.array([rk[i][1][0] for i in range(len(h))])
    assert np.degrees(rot.angle_between(got, rots[1])).max() < 0.01
    np.testing.assert_allclose(tk[1][0], trans[1], atol=1e-4)
    # a skeleton that is not the model's
    from fauna_usd.models import builtin_model

    dog = builtin_model("quadruped")
    export_bvh(
        dog,
        np.zeros((1, 3)),
        np.tile(rot.IDENTITY, (1, len(dog.hierarchy), 1)),
        tmp_path / "dog.bvh",
        fps=24.0,
    )
    bad = run_cli("key", shot_dir, "--frame", 3, "--from-bvh", tmp_path / "dog.bvh")
    assert bad.returncode == 1 and "does not match the model" in bad.stderr


def test_cli_anchor_then_solve(shot_dir):
    """Key a pose, put a snake along the left arm, anchor it at frame 1; then the
    stage's anchors and keys drive the solver to a known second pose."""
    shot = Shot.open(shot_dir)
    h, plane = shot.model.hierarchy, shot.plane
    arm = h.index("upperArmL")
    run_cli("key", shot_dir, "--frame", 1, "--segment", "upperArmL", "--rotate", "0,-35,20", check=True)
    shot = reopen(shot_dir)
    t1, q1, source = K.current_pose(shot, 1)
    assert source == "keys"
    wr, wp = forward_kinematics(h, q1, t1)
    L = wr[arm] @ h.axes[arm] * h.lengths[arm]
    perp = np.array([-L[1], L[0]]) / np.hypot(L[0], L[1])
    f = np.linspace(0.3, 0.9, 5)
    xy = wp[arm, :2] + f[:, None] * L[:2] + 0.04 * perp
    px = plane.world_to_pixels(np.column_stack([xy, np.zeros(5)]))
    pts = " ".join(f"{x:.4f},{y:.4f}" for x, y in px)
    run_cli(
        "snake",
        "add",
        shot_dir,
        "--name",
        "armL",
        "--frame",
        1,
        "--points",
        pts,
        "--segment",
        "upperArmL",
        check=True,
    )
    out = run_cli("anchor", shot_dir, "--frame", 1, check=True).stdout
    assert "upperArmL 5" in out
    shot = reopen(shot_dir)
    frames = AN.read_anchor_frames(shot.stage, "armL", {n: i for i, n in enumerate(h.names)})
    segs, local = frames[1]
    assert np.all(segs == arm)
    from fauna_usd.stage.track_inputs import read_track_inputs

    seen = read_track_inputs(shot).snake("armL").anchors_at(1)
    np.testing.assert_array_equal(seen[0], segs)  # the tracker reads what anchor wrote
    np.testing.assert_allclose(seen[1], local)
    # The contour moves as the arm would under a second pose; the solver follows.
    q2 = q1.copy()
    q2[arm] = rot.multiply(q1[arm], rot.from_axis_angle(wr[arm].T @ [0, 0, 1], np.radians(25)))
    wr2, wp2 = forward_kinematics(h, q2, t1)
    target = anchor_world(h, wr2, wp2, segs, local)[:, :2]
    r = solve_frame(h, q1, t1, segs, local, target, translate=False)
    assert np.degrees(rot.angle_between(r.rotations[arm], q2[arm])) < 0.01
    assert r.residuals.max() < 0.05 * plane.units_per_pixel
    bad = run_cli("anchor", shot_dir, "--frame", 2, "--name", "armL")
    assert bad.returncode == 1 and "no points at frame 2" in bad.stderr


def test_current_pose_prefers_keys_at_their_frame_over_the_solve(shot_dir):
    shot = Shot.open(shot_dir)
    h, paths = shot.model.hierarchy, shot.segment_paths
    solve = shot.layer("solve")
    arm, head = h.index("upperArmL"), h.index("head")
    q_solved = rot.from_euler_xyz([0, 0, 10])
    with Sdf.ChangeBlock():
        for _i, p in enumerate(paths):
            spec = Sdf.CreatePrimInLayer(solve, p)
            a = Sdf.AttributeSpec(spec, "xformOp:orient", Sdf.ValueTypeNames.Quatf)
            solve.SetTimeSample(a.path, 2.0, quatf(q_solved))
        a = Sdf.AttributeSpec(solve.GetPrimAtPath(paths[0]), "xformOp:translate", Sdf.ValueTypeNames.Double3)
        solve.SetTimeSample(a.path, 2.0, tuple(h.rest_offsets[0] + [0.3, 0, 0]))
    K.write_key(shot.layer("corrections"), paths, 2, rotations={arm: rot.IDENTITY})
    K.write_key(shot.layer("setup"), paths, 4, rotations={head: rot.IDENTITY})
    t, r, source = K.current_pose(shot, 2)
    assert source == "solve+keys"
    np.testing.assert_allclose(t, [0.3, 0, 0], atol=1e-6)
    assert rot.angle_between(r[arm], rot.IDENTITY) < 1e-6
    assert rot.angle_between(r[head], q_solved) < 1e-6  # keyed elsewhere: solved wins
    t, r, source = K.current_pose(shot, 3)
    assert source == "keys"
