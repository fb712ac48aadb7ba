"""What a new user hits first, run as a user would: values with a minus sign,
``snake snap --all``, ``preview`` of a key pose before any track."""

import shutil
from pathlib import Path

import contours_shot
import contours_synth as SY
import numpy as np
import pytest
from conftest import REPO, run_cli

from fauna_usd.cli._common import ArgumentParser, join_negative_values
from fauna_usd.stage import keys as K
from fauna_usd.stage import snakes as S
from fauna_usd.stage.shot import Shot

N = 12


@pytest.fixture
def shot_dir(tmp_path):
    """A 12-frame human shot of the generated ellipse sequence (contours_shot)."""
    return contours_shot.build_shot(tmp_path / "shot", n_frames=N)


def reopen(shot_dir) -> Shot:
    shot = Shot.open(shot_dir)
    for layer in shot.stage.GetUsedLayers():
        layer.Reload()
    return Shot.open(shot_dir)


def pts_arg(p):
    return " ".join(f"{x:.3f},{y:.3f}" for x, y in p)


# --- values that start with a minus sign ------------------------------------------------


def _toy():
    p = ArgumentParser(prog="toy")
    p.add_argument("--translate")
    p.add_argument("--points")
    p.add_argument("--rigid", action="store_true")
    p.add_argument("rest", nargs="*")
    return p


@pytest.mark.parametrize(
    "argv, want",
    [
        (["--translate", "-0.38,0,0"], ["--translate=-0.38,0,0"]),
        (["--translate", "-.5,1,2"], ["--translate=-.5,1,2"]),
        (["--points", "-3,4 5,6"], ["--points=-3,4 5,6"]),
        (["--trans", "-1,0,0"], ["--trans=-1,0,0"]),  # an unambiguous prefix
        (["--translate=-1,0,0"], ["--translate=-1,0,0"]),  # already joined
        (["--rigid", "-1"], ["--rigid", "-1"]),  # a flag takes no value
        (["--translate", "1,0,0", "-5"], ["--translate", "1,0,0", "-5"]),
        (["--", "--translate", "-1"], ["--", "--translate", "-1"]),  # after --: positional
        (["--translate", "-x"], ["--translate", "-x"]),  # not a number: left to argparse
    ],
)
def test_join_negative_values(argv, want):
    assert join_negative_values(_toy(), argv) == want


def test_parser_reads_negative_lists_as_typed():
    a = _toy().parse_args(["--translate", "-0.38,0,0", "--points", "-3,-4 5,6", "--rigid"])
    assert a.translate == "-0.38,0,0" and a.points == "-3,-4 5,6" and a.rigid


def test_every_verb_uses_the_shared_parser():
    """No verb builds a bare argparse parser, which would fail on ``--by -2,1`` again."""
    bare = [
        p.name
        for p in (REPO / "fauna_usd" / "cli").glob("*.py")
        if "argparse.ArgumentParser(" in p.read_text()
    ]
    assert bare == []


def test_key_translate_and_rotate_with_a_minus_sign(shot_dir):
    proc = run_cli("key", shot_dir, "--frame", 1, "--translate", "-0.38,0,0")
    assert proc.returncode == 0, proc.stderr
    run_cli("key", shot_dir, "--frame", 4, "--segment", "upperArmL", "--rotate", "-10,0,-40", check=True)
    shot = reopen(shot_dir)
    rk, tk = K.read_key_poses(shot.stage, shot.segment_paths)
    np.testing.assert_allclose(tk[1][0], [-0.38, 0, 0], atol=1e-6)
    from fauna_usd import rotations as rot

    i = shot.model.hierarchy.index("upperArmL")
    np.testing.assert_allclose(rot.to_euler_xyz(rk[i][1][0]), [-10, 0, -40], atol=1e-3)


def test_snake_values_with_a_minus_sign(shot_dir):
    pts = SY.seed_points(0, k=8, n_frames=N)
    run_cli("snake", "add", shot_dir, "--name", "ring", "--frame", 1, "--points", pts_arg(pts), check=True)
    run_cli("snake", "move", shot_dir, "--name", "ring", "--frame", 1, "--by", "-2,-1", check=True)
    shot = reopen(shot_dir)  # held: a prim does not keep its stage alive
    got = S.user_points(S.find_snake(shot.stage, "ring"))[1]
    np.testing.assert_allclose(got, pts + [-2, -1], atol=1e-3)
    # A point list starting with a minus sign reaches the real check, not argparse's.
    proc = run_cli("snake", "add", shot_dir, "--name", "off", "--frame", 1, "--points", "-3,4 5,6")
    assert proc.returncode == 1 and "outside" in proc.stderr and "expected one argument" not in proc.stderr, (
        proc.stderr
    )


# --- snake snap --all ---------------------------------------------------------------------


def test_snap_all_equals_snapping_each(shot_dir, tmp_path):
    rng = np.random.default_rng(4)
    for name, k in (("ring", 10), ("arc", 6)):
        rough = SY.seed_points(0, k=k, n_frames=N) + rng.normal(scale=1.2, size=(k, 2))
        run_cli(
            "snake", "add", shot_dir, "--name", name, "--frame", 1, "--points", pts_arg(rough), check=True
        )
    one_by_one = tmp_path / "copy"
    shutil.copytree(shot_dir, one_by_one)
    proc = run_cli("snake", "snap", shot_dir, "--all", "--frame", 1, check=True)
    assert proc.stdout.count("snapped") == 2
    for name in ("ring", "arc"):
        run_cli("snake", "snap", one_by_one, "--name", name, "--frame", 1, check=True)
    a, b = reopen(shot_dir), reopen(one_by_one)
    for name in ("ring", "arc"):
        got = S.user_points(S.find_snake(a.stage, name))[1]
        want = S.user_points(S.find_snake(b.stage, name))[1]
        np.testing.assert_array_equal(got, want)
        assert SY.edge_distance(SY.ellipse_at(0, N), got).mean() < 0.5


def test_snap_needs_name_or_all(shot_dir):
    assert run_cli("snake", "snap", shot_dir, "--frame", 1).returncode == 1
    assert run_cli("snake", "snap", shot_dir, "--frame", 1, "--all", "--name", "x").returncode == 1
    proc = run_cli("snake", "snap", shot_dir, "--frame", 1, "--all")
    assert proc.returncode == 1 and "no snake has points at frame 1" in proc.stderr


# --- preview of key poses -----------------------------------------------------------------


def _expected_overlay(shot, frame, label, pose=None):
    """The overlay preview must write: the plate, the outlines of ``pose`` (or none), the label."""
    from fauna_usd.kinematics import forward_kinematics
    from fauna_usd.preview import draw_overlay, ellipse_outlines
    from fauna_usd.stage.model_io import segment_colors

    model = shot.model
    outlines = None
    if pose is not None:
        wr, wp = forward_kinematics(model.hierarchy, pose[1], pose[0])
        outlines = ellipse_outlines(model, wr, wp, shot.plane)
    colors = segment_colors(len(model.hierarchy))[model.anatomy.segments]
    return draw_overlay(
        shot.read_frame(frame),
        plane=shot.plane,
        outlines=outlines,
        outline_colors=colors,
        snakes={},
        anchors={},
        label=label,
    )


def _overlay(folder: Path, frame: int) -> np.ndarray:
    from fauna_usd.images import read_image

    return np.round(read_image(folder / f"overlay.{frame:04d}.png") * 255).astype(np.uint8)


def test_preview_draws_the_key_pose_where_nothing_is_solved(shot_dir, tmp_path):
    run_cli("preview", shot_dir, "--out", tmp_path / "none", "--frames", "6:6", "--no-video", check=True)
    shot = reopen(shot_dir)
    np.testing.assert_array_equal(_overlay(tmp_path / "none", 6), _expected_overlay(shot, 6, "frame 6"))
    run_cli("key", shot_dir, "--frame", 1, "--translate", "-0.2,-0.3,0", check=True)
    run_cli("key", shot_dir, "--frame", 12, "--segment", "thighL", "--rotate", "0,0,-50", check=True)
    run_cli("preview", shot_dir, "--out", tmp_path / "keys", "--frames", "6:6", "--no-video", check=True)
    shot = reopen(shot_dir)
    rk, tk = K.read_key_poses(shot.stage, shot.segment_paths)
    pose = K.key_pose(shot.model.hierarchy, rk, tk, 6)
    got = _overlay(tmp_path / "keys", 6)
    np.testing.assert_array_equal(got, _expected_overlay(shot, 6, "frame 6 keys", pose))
    assert np.abs(got.astype(int) - _overlay(tmp_path / "none", 6)).sum() > 1000  # outlines drawn


def test_preview_labels_solved_frames(shot_dir, tmp_path):
    from fauna_usd.stage.model_io import write_poses

    run_cli("key", shot_dir, "--frame", 1, "--translate", "0.1,0,0", check=True)
    shot = reopen(shot_dir)
    h = shot.model.hierarchy
    from fauna_usd import rotations as rot

    rots = np.tile(rot.IDENTITY, (1, len(h), 1))
    rots[0, h.index("shinR")] = rot.from_euler_xyz(np.array([0.0, 0.0, 30.0]))
    trans = (h.rest_offsets[0] + [0.3, -0.2, 0.0])[None]
    write_poses(shot.layer("solve"), shot.segment_paths, np.array([6.0]), trans, rots)
    shot.save("solve")
    run_cli("preview", shot_dir, "--out", tmp_path / "out", "--frames", "5:6", "--no-video", check=True)
    shot = reopen(shot_dir)
    np.testing.assert_array_equal(
        _overlay(tmp_path / "out", 6),
        _expected_overlay(shot, 6, "frame 6 solved", (trans[0] - h.rest_offsets[0], rots[0])),
    )
    rk, tk = K.read_key_poses(shot.stage, shot.segment_paths)
    np.testing.assert_array_equal(
        _overlay(tmp_path / "out", 5), _expected_overlay(shot, 5, "frame 5 keys", K.key_pose(h, rk, tk, 5))
    )
