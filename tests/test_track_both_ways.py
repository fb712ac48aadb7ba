"""Two-way tracking (TrackOptions.both_ways): a backward pass blended into the forward one."""

import shutil

import figure_shot
import numpy as np
import pytest
from conftest import FIGURE_FRAMES, FIGURE_OPTIONS, copy_shot, run_cli
from pxr import Sdf

from fauna_usd import rotations as rot
from fauna_usd.stage.model_io import read_poses
from fauna_usd.stage.shot import Shot
from fauna_usd.stage.track_inputs import read_track_inputs
from fauna_usd.track import TrackOptions, track
from fauna_usd.two_way import forward_weights, reset_frames

N = FIGURE_FRAMES
FIGURE = FIGURE_OPTIONS


def test_forward_weights_fall_linearly_between_resets():
    w = forward_weights(np.arange(1, 11), np.array([1, 5, 8]))
    np.testing.assert_allclose(w, [1, 3 / 4, 2 / 4, 1 / 4, 1, 2 / 3, 1 / 3, 1, 1, 1])
    # Before the first reset only the backward pass has started afresh.
    np.testing.assert_allclose(
        forward_weights(np.arange(1, 8), np.array([3, 6])), [0, 0, 1, 2 / 3, 1 / 3, 1, 1]
    )
    assert forward_weights(np.arange(3), np.zeros(0, int)).tolist() == [1, 1, 1]


def test_backward_pass_holds_the_later_anchors():
    from fauna_usd.stage.track_inputs import TrackSnake

    a1 = (np.array([0, 1]), np.zeros((2, 3)))
    a10 = (np.array([1, 1]), np.ones((2, 3)))
    snake = TrackSnake(input=None, anchors={1: a1, 10: a10})
    assert snake.anchors_at(0) is None and snake.anchors_at(5)[1][0, 0] == 0.0
    assert snake.anchors_at(5, later=True)[1][0, 0] == 1.0  # the next anchor frame
    assert snake.anchors_at(12, later=True)[1][0, 0] == 1.0  # none later: the held ones
    assert snake.anchors_at(0, later=True)[1][0, 0] == 0.0


@pytest.fixture
def built(figure24):
    """The untracked figure shot and its truth (shared by the session: read-only)."""
    return figure24


def _tracked(built, tmp_path, name, **options):
    shot_dir = copy_shot(built / "shot", tmp_path / name)
    summary = track(Shot.open(shot_dir), TrackOptions(**options))
    return shot_dir, summary


@pytest.fixture(scope="module")
def two_way(figure24, tmp_path_factory):
    """The figure shot tracked both ways, uninterrupted: ``(shot_dir, summary)``, read-only."""
    return _tracked(figure24, tmp_path_factory.mktemp("two_way"), "two", **{**FIGURE, "both_ways": True})


def _angle_errors(built, shot_dir):
    truth = np.load(built / "truth.npz")
    shot = Shot.open(shot_dir)
    _, rots = read_poses(shot.stage, shot.segment_paths, range(1, N + 1))
    return np.abs(np.degrees(rot.to_rotvec(rots)[..., 2]) - truth["angles"]), rots


def test_two_way_track_is_at_least_as_good_and_consistent(built, figure24_tracked, two_way):
    shot = Shot.open(built / "shot")
    resets = reset_frames(read_track_inputs(shot), shot.frames)
    assert resets.tolist() == [1, N]  # keys at the first and last frame
    one_dir, one = figure24_tracked  # one way, the same settings
    two_dir, two = two_way
    e1, r1 = _angle_errors(built, one_dir)
    e2, r2 = _angle_errors(built, two_dir)
    print(
        f"\nfigure shot: one-way mean {e1.mean(0).round(2)} max {e1.max(0).round(2)}; "
        f"two-way mean {e2.mean(0).round(2)} max {e2.max(0).round(2)} deg; residual "
        f"{one.overall_residual():.3f} / {two.overall_residual():.3f} px"
    )
    assert e2.mean() <= 1.05 * e1.mean() and e2.max() < 3.0
    # The backward pass changed the frames between the resets, not the resets themselves
    # (frame 1 is keyed and has user points; frame 24 is keyed).
    d = np.degrees(rot.angle_between(r1, r2))
    assert d[0].max() < 1e-3 and d[-1].max() < 1e-3 and d[1:-1].max() > 0.05
    # A keyed pose holds at its key frame, whatever the drifted contours pull.
    from fauna_usd.kinematics import interpolate_pose
    from fauna_usd.stage.keys import read_key_poses

    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    _, key_r = interpolate_pose(shot.model.hierarchy, rk, None, [N])
    assert np.degrees(rot.angle_between(r1[-1], key_r[0])).max() < 1e-3
    # What was written agrees with itself: the blended points sit on the blended model.
    assert two.overall_residual() < 0.5
    assert sorted(two.mean_residual) == list(range(1, N + 1))
    for name in ("setup", "corrections"):
        assert (two_dir / f"{name}.usda").read_text() == (built / "shot" / f"{name}.usda").read_text()


def test_two_way_track_interrupted_in_the_backward_pass_resumes_to_the_same_result(built, two_way, tmp_path):
    ref_dir, _ = two_way
    shot_dir = copy_shot(built / "shot", tmp_path / "cut")

    def stop_in_backward(done, total, extra=""):
        if extra == "backward":
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        track(Shot.open(shot_dir), TrackOptions(**{**FIGURE, "both_ways": True}), progress=stop_in_backward)
    rec = dict(Sdf.Layer.OpenAsAnonymous(str(shot_dir / "solve.usda")).customLayerData["fauna"])
    assert rec["lastFrame"] == N and not rec["complete"] and rec["options"]["bothWays"]
    run_cli("track", shot_dir, "--resume", check=True)
    rec = dict(Sdf.Layer.OpenAsAnonymous(str(shot_dir / "solve.usda")).customLayerData["fauna"])
    assert rec["complete"]
    a, b = Shot.open(shot_dir), Shot.open(ref_dir)
    t_a, r_a = read_poses(a.stage, a.segment_paths, range(1, N + 1))
    t_b, r_b = read_poses(b.stage, b.segment_paths, range(1, N + 1))
    np.testing.assert_allclose(r_a * np.sign(np.sum(r_a * r_b, -1, keepdims=True)), r_b, atol=1e-6)
    np.testing.assert_allclose(t_a, t_b, atol=1e-6)
    # A finished two-way track is not run again by --resume.
    out = run_cli("track", shot_dir, "--resume", check=True)
    assert "nothing to resume" in out.stdout and "wrote" not in out.stdout


@pytest.mark.xfail(
    strict=True,
    reason="since the 2026-12-18 contour defaults (side term, search, kept spacing) the one-way "
    "track no longer drifts on this shot (leaf 1.26 deg mean) and the two-way blend is the worse "
    "one (leaf 11.8 deg mean, 34 max): the backward pass does not gain from the new snap",
)
def test_two_way_track_starts_backward_from_the_key_not_the_drift(tmp_path):
    """A short shot whose forward contours drift by its last key frame (12 frames): the
    backward pass starts from the key there, so the two-way track is the better one."""
    folder = tmp_path / "short"
    figure_shot.build(folder, n=12)
    truth = np.load(folder / "truth.npz")
    errors = []
    for name, extra in (("one", {}), ("two", {"both_ways": True})):
        shot_dir = tmp_path / name
        shutil.copytree(folder / "shot", shot_dir)
        track(Shot.open(shot_dir), TrackOptions(**{**FIGURE, **extra}))
        shot = Shot.open(shot_dir)
        _, rots = read_poses(shot.stage, shot.segment_paths, range(1, 13))
        errors.append(np.abs(np.degrees(rot.to_rotvec(rots)[..., 2]) - truth["angles"]))
    one, two = errors
    print(
        f"\n12-frame figure shot: one-way mean {one.mean(0).round(2)} max {one.max(0).round(2)}; "
        f"two-way mean {two.mean(0).round(2)} max {two.max(0).round(2)} deg"
    )
    assert two.mean() < 0.75 * one.mean() and two.max() < one.max()
