"""The tracker end to end on a generated shot with known motion (paper Figure 1):
accuracy against key interpolation, corrections as layers, kill and resume,
filtering, hand-off and review."""

import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import FIGURE_FRAMES, FIGURE_OPTIONS, copy_shot, run_cli
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from fauna_usd import rotations as rot
from fauna_usd.errors import InputError
from fauna_usd.kinematics import forward_kinematics, interpolate_pose
from fauna_usd.stage.keys import read_key_poses
from fauna_usd.stage.model_io import read_poses
from fauna_usd.stage.shot import Shot
from fauna_usd.stage.solve_io import journal_progress
from fauna_usd.track import TrackOptions, track

N = FIGURE_FRAMES


@pytest.fixture
def built(figure24):
    """The untracked figure shot and its truth (shared by the session: read-only)."""
    return figure24


@pytest.fixture
def shot_dir(built, tmp_path):
    """A fresh copy of the untracked shot (its truth beside it)."""
    shutil.copy(built / "truth.npz", tmp_path / "truth.npz")
    return copy_shot(built / "shot", tmp_path / "shot")


@pytest.fixture
def tracked(figure24_tracked):
    """The shot tracked once, uninterrupted, with the figure's settings (conftest.FIGURE_OPTIONS;
    shared by the session: read-only for the tests)."""
    return figure24_tracked


def in_plane_angles(rotations):
    """In-plane joint angles in degrees (the figure only turns about Z)."""
    return np.degrees(rot.to_rotvec(rotations)[..., 2])


def solved(shot_dir):
    shot = Shot.open(shot_dir)
    return read_poses(shot.stage, shot.segment_paths, range(1, N + 1))


def test_track_recovers_the_motion_far_better_than_key_interpolation(built, tracked, capsys):
    shot_dir, summary = tracked
    truth = np.load(built / "truth.npz")
    shot = Shot.open(shot_dir)
    trans, rots = solved(shot_dir)
    err = np.abs(in_plane_angles(rots) - truth["angles"])
    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    _, krots = interpolate_pose(shot.model.hierarchy, rk, tk, np.arange(1, N + 1))
    key_err = np.abs(in_plane_angles(krots) - truth["angles"])
    with capsys.disabled():
        print(
            f"\nfigure shot, {N} frames: joint angle error, track mean {err.mean(axis=0).round(2)} "
            f"max {err.max(axis=0).round(2)} deg; key interpolation max {key_err.max(axis=0).round(1)} deg; "
            f"mean residual {summary.overall_residual():.3f} px"
        )
    assert key_err.max() > 10.0
    assert err.mean() < 1.0 and np.all(err.mean(axis=0) < 2.0)
    assert err.max() < 3.0
    # No out-of-plane motion was invented: the figure stays in the plane.
    assert np.abs(rot.to_rotvec(rots)[..., :2]).max() < np.radians(1.0)
    assert summary.overall_residual() < 0.5
    assert sorted(summary.mean_residual) == list(range(1, N + 1))


def test_track_writes_only_solve_and_the_stage_validates(built, tracked):
    shot_dir, _ = tracked
    for name in ("setup", "corrections"):
        assert (shot_dir / f"{name}.usda").read_text() == (built / "shot" / f"{name}.usda").read_text()
    from fauna_usd.stage.validate import validate_stage

    stage = Usd.Stage.Open(str(shot_dir / "shot.usda"))
    errors = [f for f in validate_stage(stage) if f.severity == "error"]
    assert errors == [], "\n".join(map(str, errors))
    snake = stage.GetPrimAtPath("/Shot/Snakes/c_end")
    for attr in ("fauna:points", "fauna:visible", "fauna:residual", "points"):
        assert snake.GetAttribute(attr).GetNumTimeSamples() == N
    anchors = stage.GetPrimAtPath("/Shot/Anchors/c_end")
    assert anchors.IsA(UsdGeom.Points) and anchors.GetAttribute("points").GetNumTimeSamples() == N


def test_one_frame_correction_changes_that_frame_and_after_and_hides_nothing(tracked, shot_dir):
    ref_dir, _ = tracked
    before_t, before_r = solved(ref_dir)
    # The user moves the c_end snake at frame 12 by 2 px in corrections.usda.
    shot = Shot.open(ref_dir)
    pts = np.array(shot.stage.GetPrimAtPath("/Shot/Snakes/c_end").GetAttribute("fauna:points").Get(12))
    moved = " ".join(f"{x:.3f},{y + 2.0:.3f}" for x, y in pts)
    run_cli(
        "snake",
        "add",
        shot_dir,
        "--name",
        "c_end",
        "--frame",
        "12",
        "--points",
        moved,
        "--layer",
        "corrections",
        check=True,
    )
    setup_text = (shot_dir / "setup.usda").read_text()
    track(Shot.open(shot_dir), TrackOptions(**FIGURE_OPTIONS))
    assert (shot_dir / "setup.usda").read_text() == setup_text
    shot = Shot.open(shot_dir)
    # Nothing hidden: setup's key poses and user points at frame 1 still count.
    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    assert list(tk[0]) == [1.0, float(N)]
    from fauna_usd.stage.snakes import find_snake, user_points

    assert sorted(user_points(find_snake(shot.stage, "c_end"))) == [1, 12]
    after_t, after_r = solved(shot_dir)
    ang_b, ang_a = in_plane_angles(before_r), in_plane_angles(after_r)
    np.testing.assert_allclose(ang_a[:11], ang_b[:11], atol=1e-4)  # frames 1..11 unchanged
    assert np.abs(ang_a[11] - ang_b[11]).max() > 0.5  # frame 12 follows the correction
    got = np.array(shot.stage.GetPrimAtPath("/Shot/Snakes/c_end").GetAttribute("fauna:points").Get(12))
    np.testing.assert_allclose(got, pts + [0.0, 2.0], atol=1e-3)


def _progress(solve_path):
    """The progress a resume would start from: solve.usda's record and its journal."""
    return journal_progress(solve_path.parent)[0]


def test_killed_track_resumes_to_the_same_result(tracked, shot_dir):
    ref_dir, _ = tracked
    cmd = [
        sys.executable,
        "-m",
        "fauna_usd",
        "track",
        str(shot_dir),
        "--checkpoint-every",
        "3",
        "--across-edges",
        "--velocity",
        "1",
        "--refine",
        "0",
        "--one-way",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    try:
        while time.time() < deadline:
            rec = _progress(shot_dir / "solve.usda")
            if rec and rec["lastFrame"] >= 9:
                break
            if proc.poll() is not None:
                pytest.fail("the track finished before it could be killed")
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    rec = _progress(shot_dir / "solve.usda")
    assert rec and not rec["complete"] and 9 <= rec["lastFrame"] < N
    # What is left behind is consistent: exactly the checkpointed frames, in solve.usda (its
    # first checkpoint) and the journal (the later ones).
    layer = Sdf.Layer.FindOrOpen(str(shot_dir / "solve.usda"))
    times = layer.ListTimeSamplesForPath("/Shot/Snakes/c_end.fauna:points")
    journal = journal_progress(shot_dir)[1]
    assert [int(t) for t in times] + journal == list(range(1, rec["lastFrame"] + 1))
    out = run_cli("track", shot_dir, "--resume", check=True)
    assert f"resumed at frame {rec['lastFrame'] + 1}" in out.stdout
    t_a, r_a = solved(shot_dir)
    t_b, r_b = solved(ref_dir)
    np.testing.assert_allclose(r_a * np.sign(np.sum(r_a * r_b, -1, keepdims=True)), r_b, atol=1e-6)
    np.testing.assert_allclose(t_a, t_b, atol=1e-6)
    assert _progress(shot_dir / "solve.usda")["complete"]


def test_filter_export_and_preview(tracked, tmp_path):
    src, _ = tracked
    shot_dir = copy_shot(src, tmp_path / "shot")
    run_cli("filter", shot_dir, "--gaussian", "1.5", check=True)
    run_cli("filter", shot_dir, "--mean", "3", check=True)
    shot = Shot.open(shot_dir)
    raw_t, raw_r = read_poses(shot.stage, shot.segment_paths, range(1, N + 1))
    f_t, f_r = read_poses(shot.stage, shot.segment_paths, range(1, N + 1), filtered=True)
    assert shot.model_prim.GetAttribute("fauna:filter").Get() == "mean width=3"
    assert np.abs(f_t - raw_t).max() > 0  # filtered differs, raw kept
    np.testing.assert_allclose(raw_r, solved(src)[1])
    skel, bvh = tmp_path / "figure_skel.usda", tmp_path / "figure.bvh"
    run_cli("export", shot_dir, "--skel", skel, "--bvh", bvh, check=True)
    wr, wp = forward_kinematics(shot.model.hierarchy, raw_r, raw_t - shot.model.hierarchy.rest_offsets[0])
    stage = Usd.Stage.Open(str(skel))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache.Populate(root, Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath(f"{root.GetPath()}/Skeleton")))
    for k in (0, 11, N - 1):
        xf = query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(k + 1)))
        np.testing.assert_allclose([np.array(x)[3, :3] for x in xf], wp[k], atol=1e-4)
    bvhio = pytest.importorskip("bvhio")
    hier = bvhio.readAsHierarchy(str(bvh))
    for k in (0, 11, N - 1):
        hier.loadPose(k)
        pos = {j.Name: np.array(j.PositionWorld) for j, _, _ in hier.layout()}
        np.testing.assert_allclose([pos[n] for n in shot.model.hierarchy.names], wp[k], atol=1e-4)
    run_cli("export", shot_dir, "--skel", tmp_path / "filtered.usda", "--filtered", check=True)
    prev = tmp_path / "preview"
    run_cli("preview", shot_dir, "--out", prev, "--frames", "1:4", check=True)
    assert sorted(p.name for p in prev.glob("overlay.*.png")) == [f"overlay.{f:04d}.png" for f in range(1, 5)]
    assert (prev / "overlay.mp4").stat().st_size > 0
    assert (prev / "root.png").is_file() and (prev / "curves_b.png").is_file()


def test_track_cli_summary_and_bad_input(shot_dir):
    bad = run_cli("track", shot_dir, "--frames", "5:99")
    assert bad.returncode == 1 and "outside the plate's range 1..24" in bad.stderr
    bad = run_cli("track", shot_dir, "--resume")
    assert bad.returncode == 1 and "no interrupted track to resume" in bad.stderr
    ok = run_cli("track", shot_dir, "--frames", "1:6", "--occlusion", "analytic", check=True)
    assert "tracked 6 frames" in ok.stdout and "mean residual" in ok.stdout and "solve" in ok.stdout


def test_solve_tolerance_is_pixels_on_the_plate(shot_dir):
    """--solve-tolerance (pixels) reaches each frame's solve in world units; a loose one
    stops the passes earlier; the robust noise floor stays ROBUST_FLOOR_PX whatever
    the tolerance (so it does not change which points are outliers); the CLI value is
    recorded for --resume; a non-positive or infinite one is refused with the option
    named."""
    from fauna_usd.solve import solve_frame
    from fauna_usd.stage.solve_io import read_progress
    from fauna_usd.track import ROBUST_FLOOR_PX

    upp = Shot.open(shot_dir).plane.units_per_pixel
    passes = {}
    for px in (0.001, 0.5):
        calls = passes[px] = []

        def recording(*args, options=None, **kw):
            res = solve_frame(*args, options=options, **kw)
            calls.append((options.tolerance, options.robust_min_scale, res.passes))  # noqa: B023 - called in this iteration
            return res

        track(
            Shot.open(shot_dir),
            TrackOptions(frames=range(1, 7), occlusion="analytic", solve_tolerance=px, solver=recording),
        )
        assert calls and all(tol == pytest.approx(px * upp) for tol, _, _ in calls)
        assert all(floor == pytest.approx(ROBUST_FLOOR_PX * upp) for _, floor, _ in calls)
    assert len(passes[0.001]) == len(passes[0.5])
    assert sum(n for _, _, n in passes[0.5]) < sum(n for _, _, n in passes[0.001])
    run_cli(
        "track",
        shot_dir,
        "--frames",
        "1:3",
        "--occlusion",
        "analytic",
        "--solve-tolerance",
        "0.25",
        check=True,
    )
    assert read_progress(Shot.open(shot_dir))["options"]["solveTolerance"] == 0.25
    for value in ("0", "inf"):
        bad = run_cli("track", shot_dir, "--solve-tolerance", value)
        assert (
            bad.returncode == 1
            and "--solve-tolerance" in bad.stderr
            and "positive number" in bad.stderr
            and bad.stderr.count("\n") == 1
        )


def _interrupt(shot_dir, last_frame, edit_options):
    """Make the solve layer's progress record say the track stopped after
    ``last_frame``, its options changed by ``edit_options(dict)``."""
    layer = Sdf.Layer.FindOrOpen(str(shot_dir / "solve.usda"))
    data = dict(layer.customLayerData)
    rec = dict(data["fauna"])
    options = dict(rec["options"])
    edit_options(options)
    rec.update(lastFrame=last_frame, complete=False, options=options)
    data["fauna"] = rec
    layer.customLayerData = data
    layer.Save()


def test_resume_of_a_track_recorded_before_the_solve_tolerance(shot_dir):
    """A progress record without solveTolerance (tracks made before the option)
    resumes with the solver's own tolerance, as those frames were solved, not
    with the --solve-tolerance given now; a recorded one wins over the value given
    now, and a bad recorded one is refused as the record's."""
    from fauna_usd.solve import solve_frame
    from fauna_usd.stage.solve_io import read_progress

    seen = []

    def recording(*args, options=None, **kw):
        seen.append((options.tolerance, options.robust_min_scale))
        return solve_frame(*args, options=options, **kw)

    track(Shot.open(shot_dir), TrackOptions(frames=range(1, 7), occlusion="analytic"))
    _interrupt(shot_dir, 3, lambda o: o.pop("solveTolerance"))
    summary = track(Shot.open(shot_dir), TrackOptions(resume=True, solve_tolerance=0.3, solver=recording))
    # two solves a frame: the key prior's first solve measures the points' misfit
    assert summary.resumed_from == 4 and len(seen) == 2 * 3
    assert all(t == (None, None) for t in seen)
    assert "solveTolerance" not in read_progress(Shot.open(shot_dir))["options"]

    upp = Shot.open(shot_dir).plane.units_per_pixel
    seen.clear()
    _interrupt(shot_dir, 3, lambda o: o.update(solveTolerance=0.02))
    track(Shot.open(shot_dir), TrackOptions(resume=True, solve_tolerance=0.3, solver=recording))
    assert len(seen) == 2 * 3 and all(t == pytest.approx(0.02 * upp) for t, _ in seen)

    _interrupt(shot_dir, 3, lambda o: o.update(solveTolerance=0.0))
    with pytest.raises(InputError, match="recorded solveTolerance must be a positive number of pixels"):
        track(Shot.open(shot_dir), TrackOptions(resume=True))
