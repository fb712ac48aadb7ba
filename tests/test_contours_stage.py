"""The contours room on a real shot on disk: snake prims, the snake verb,
and tracking with no model into solve.usda."""

import json

import contours_shot
import contours_synth as SY
import numpy as np
import pytest
from pxr import Sdf, Usd

from fauna_usd.cli import snake as cli
from fauna_usd.errors import InputError, StageError
from fauna_usd.stage import snakes as S
from fauna_usd.track import TrackOptions, track

N = 12
FIRST = 1


def track_snakes(shot, frames, progress=None):
    """Run ``track --snakes-only`` over ``frames``; return what solve.usda holds,
    ``{name: {frame: (points, visible)}}``, for the frames of the run."""
    frames = range(frames.start, frames.stop)
    track(shot, TrackOptions(frames=frames, snakes_only=True), progress=progress)
    reread = contours_shot.open_shot(shot.dir)
    return {
        p.GetName(): {f: v for f, v in S.tracked_points(p).items() if f in frames}
        for p in S.snake_prims(reread.stage)
    }


def pts_arg(p):
    return " ".join(f"{x:.3f},{y:.3f}" for x, y in p)


@pytest.fixture
def shot_dir(tmp_path):
    return contours_shot.build_shot(tmp_path / "shot", n_frames=N, first=FIRST)


def seed(i=0, k=14):
    return SY.seed_points(i, k=k, n_frames=N)


def test_add_creates_a_basis_curves_snake_in_setup(shot_dir):
    assert (
        cli.main(
            [
                "add",
                str(shot_dir),
                "--name",
                "body",
                "--frame",
                "1",
                "--points",
                pts_arg(seed()),
                "--rigid",
                "--segment",
                "chest",
            ]
        )
        == 0
    )
    shot = contours_shot.open_shot(shot_dir)
    prim = shot.stage.GetPrimAtPath("/Shot/Snakes/body")
    assert prim.GetTypeName() == "FaunaSnake" and prim.IsA(Usd.Typed)
    assert prim.GetAttribute("type").Get() == "linear"
    assert list(prim.GetAttribute("curveVertexCounts").Get()) == [14]
    assert prim.GetAttribute("fauna:rigid").Get() is True
    assert prim.GetAttribute("fauna:segment").Get() == "chest"
    np.testing.assert_allclose(S.user_points(prim)[1], seed(), atol=1e-3)
    setup = Sdf.Layer.FindOrOpen(str(shot_dir / "setup.usda"))
    assert setup.GetPrimAtPath("/Shot/Snakes/body") is not None
    corr = Sdf.Layer.FindOrOpen(str(shot_dir / "corrections.usda"))
    assert corr.GetPrimAtPath("/Shot/Snakes/body") is None


def test_bad_input_gives_clear_errors(shot_dir):
    base = ["add", str(shot_dir), "--name", "s", "--frame", "1", "--points"]
    with pytest.raises(InputError, match="outside the 160x120 plate"):
        cli.main(base + ["10,10 170,20"])
    with pytest.raises(InputError, match="at least 2"):
        cli.main(base + ["10,10"])
    with pytest.raises(InputError, match="not numeric"):
        cli.main(base + ["10,10 a,b"])
    with pytest.raises(InputError, match="not a point"):
        cli.main(base + ["10,10 20"])
    with pytest.raises(InputError, match="outside the plate's range 1..12"):
        cli.main(["add", str(shot_dir), "--name", "s", "--frame", "13", "--points", "1,1 2,2"])
    with pytest.raises(InputError, match="not a valid USD prim name"):
        cli.main(["add", str(shot_dir), "--name", "9x", "--frame", "1", "--points", "1,1 2,2"])
    with pytest.raises(InputError, match="no snake named 'nope'"):
        cli.main(["move", str(shot_dir), "--name", "nope", "--frame", "1", "--by", "1,1"])
    with pytest.raises(InputError, match="no snake named"):
        cli.main(["remove", str(shot_dir), "--name", "nope"])
    cli.main(base + ["10,10 20,20 30,30"])
    with pytest.raises(InputError, match="has 3 points, got 2"):
        cli.main(["add", str(shot_dir), "--name", "s", "--frame", "2", "--points", "1,1 2,2"])
    with pytest.raises(InputError, match="no points at frame 5"):
        cli.main(["move", str(shot_dir), "--name", "s", "--frame", "5", "--by", "1,1"])
    with pytest.raises(InputError, match="index"):
        cli.main(["move", str(shot_dir), "--name", "s", "--frame", "1", "--point", "3", "--to", "1,1"])
    with pytest.raises(SystemExit):
        cli.main(["move", str(shot_dir), "--name", "s", "--frame", "1", "--point", "1"])


def test_move_writes_sparse_user_points_to_the_chosen_layer(shot_dir):
    cli.main(["add", str(shot_dir), "--name", "s", "--frame", "1", "--points", "10,10 20,10 30,10"])
    cli.main(["move", str(shot_dir), "--name", "s", "--frame", "1", "--by", "5,2", "--layer", "corrections"])
    shot = contours_shot.open_shot(shot_dir)
    prim = S.find_snake(shot.stage, "s")
    np.testing.assert_allclose(S.user_points(prim)[1], [[15, 12], [25, 12], [35, 12]])
    setup = Sdf.Layer.FindOrOpen(str(shot_dir / "setup.usda"))
    attr = setup.GetAttributeAtPath("/Shot/Snakes/s.fauna:userPoints")
    np.testing.assert_allclose(
        np.array(setup.QueryTimeSample(attr.path, 1.0)), [[10, 10], [20, 10], [30, 10]]
    )  # setup untouched
    cli.main(
        ["move", str(shot_dir), "--name", "s", "--frame", "1", "--by", "0,0", "--rotate", "90"]
    )  # setup (default) is weaker: corrections still win
    cli.main(
        [
            "move",
            str(shot_dir),
            "--name",
            "s",
            "--frame",
            "1",
            "--point",
            "2",
            "--to",
            "40,40",
            "--layer",
            "corrections",
        ]
    )
    shot = contours_shot.open_shot(shot_dir)
    np.testing.assert_allclose(
        S.user_points(S.find_snake(shot.stage, "s"))[1], [[15, 12], [25, 12], [40, 40]]
    )


def test_track_snakes_follows_the_edge_and_writes_only_solve(shot_dir, capsys):
    cli.main(["add", str(shot_dir), "--name", "ring", "--frame", "1", "--points", pts_arg(seed())])
    cli.main(
        [
            "add",
            str(shot_dir),
            "--name",
            "arc",
            "--frame",
            "1",
            "--points",
            pts_arg(SY.ellipse_points(SY.ellipse_at(0, N), np.linspace(0.2, 1.8, 6))),
        ]
    )
    before = {n: (shot_dir / f"{n}.usda").read_text() for n in ("setup", "corrections")}
    shot = contours_shot.open_shot(shot_dir)
    seen = []
    results = track_snakes(shot, range(1, N + 1), progress=lambda done, total, extra: seen.append(done))
    assert seen == list(range(1, N + 1))
    for n in ("setup", "corrections"):
        assert (shot_dir / n).with_suffix(".usda").read_text() == before[n]
    shot = contours_shot.open_shot(shot_dir)  # read back from disk
    errors = []
    for name in ("ring", "arc"):
        prim = S.find_snake(shot.stage, name)
        tracked = S.tracked_points(prim)
        assert sorted(tracked) == list(range(1, N + 1))
        for f, (p, vis) in tracked.items():
            assert np.all(np.isfinite(p)) and vis.all()
            errors.append(SY.edge_distance(SY.ellipse_at(f - FIRST, N), p).mean())
        world = np.array(prim.GetAttribute("points").Get(5))
        np.testing.assert_allclose(world[:, :2], shot.plane.pixels_to_world(tracked[5][0])[:, :2], atol=1e-5)
        assert np.all(world[:, 2] > shot.plate_prim.GetAttribute("fauna:depth").Get())
        np.testing.assert_allclose(results[name][5][0], tracked[5][0], atol=1e-4)
    with capsys.disabled():
        print(
            f"\nUSD track (flow, {N} frames, 4 px/frame): mean edge error "
            f"{np.mean(errors):.3f} px, worst {np.max(errors):.3f} px"
        )
    assert np.mean(errors) < 1.5
    solve = Sdf.Layer.FindOrOpen(str(shot_dir / "solve.usda"))
    assert solve.GetPrimAtPath("/Shot/Snakes/ring").specifier == Sdf.SpecifierOver
    out = shot_dir / "pts.json"
    cli.main(["points", str(shot_dir), "--json", str(out)])
    data = json.loads(out.read_text())
    assert set(data) == {"ring", "arc"} and sorted(map(int, data["ring"])) == list(range(1, N + 1))
    assert len(data["arc"]["3"]["points"]) == 6 and data["arc"]["3"]["visible"] == [True] * 6
    np.testing.assert_allclose(data["ring"]["1"]["points"], seed(), atol=1e-3)
    cli.main(["list", str(shot_dir)])
    listing = capsys.readouterr().out
    assert "ring: 14 points" in listing and "tracked frames 12" in listing


def test_a_one_frame_correction_changes_that_frame_and_hides_nothing(shot_dir):
    cli.main(["add", str(shot_dir), "--name", "ring", "--frame", "1", "--points", pts_arg(seed())])
    shot = contours_shot.open_shot(shot_dir)
    first = track_snakes(shot, range(1, N + 1))["ring"]
    fix = seed(6) + 0.25
    cli.main(
        [
            "add",
            str(shot_dir),
            "--name",
            "ring",
            "--frame",
            "7",
            "--points",
            pts_arg(fix),
            "--layer",
            "corrections",
        ]
    )
    shot = contours_shot.open_shot(shot_dir)
    prim = S.find_snake(shot.stage, "ring")
    assert sorted(S.user_points(prim)) == [1, 7]  # setup's frame 1 is not hidden
    second = track_snakes(shot, range(1, N + 1))["ring"]
    np.testing.assert_allclose(second[7][0], fix, atol=1e-3)
    for f in range(1, 7):
        np.testing.assert_allclose(second[f][0], first[f][0])
    shot = contours_shot.open_shot(shot_dir)
    np.testing.assert_allclose(S.resolved_points(S.find_snake(shot.stage, "ring"))[7][0], fix, atol=1e-3)


def test_partial_range_keeps_other_frames_and_seeds_from_them(shot_dir):
    cli.main(["add", str(shot_dir), "--name", "ring", "--frame", "1", "--points", pts_arg(seed())])
    shot = contours_shot.open_shot(shot_dir)
    full = track_snakes(shot, range(1, N + 1))["ring"]
    shot = contours_shot.open_shot(shot_dir)
    part = track_snakes(shot, range(8, N + 1))["ring"]
    assert sorted(part) == list(range(8, N + 1))
    for f in range(8, N + 1):
        np.testing.assert_allclose(part[f][0], full[f][0], atol=1e-4)
    shot = contours_shot.open_shot(shot_dir)
    assert sorted(S.tracked_points(S.find_snake(shot.stage, "ring"))) == list(range(1, N + 1))
    with pytest.raises(InputError, match="outside the plate's range"):
        track_snakes(shot, range(10, 20))


def test_disabled_frames_get_no_points(shot_dir):
    cli.main(["add", str(shot_dir), "--name", "ring", "--frame", "1", "--points", pts_arg(seed())])
    shot = contours_shot.open_shot(shot_dir)
    prim = S.find_snake(shot.stage, "ring")
    with shot.editing("setup"):
        prim.GetAttribute("fauna:enabled").Set(False, 4)
        prim.GetAttribute("fauna:enabled").Set(True, 6)
    shot.save("setup")
    res = track_snakes(shot, range(1, N + 1))["ring"]
    assert 4 not in res and 5 not in res and 6 in res and 3 in res
    assert res[3][1].all()


def test_non_finite_points_are_never_written(shot_dir):
    # coincident user points (a degenerate edge) track to finite points
    cli.main(["add", str(shot_dir), "--name", "d", "--frame", "1", "--points", "40,40 40,40 60,50 60,50"])
    res = track_snakes(contours_shot.open_shot(shot_dir), range(1, 4))["d"]
    assert all(np.all(np.isfinite(p)) for p, _ in res.values())
    from fauna_usd.results import FrameResult, SnakeResult
    from fauna_usd.stage.solve_io import SolveWriter

    shot = contours_shot.open_shot(shot_dir)
    writer = SolveWriter(shot, ["d"], snakes_only=True)
    before = np.array(shot.layer("solve").QueryTimeSample("/Shot/Snakes/d.fauna:points", 2.0))
    with pytest.raises(StageError, match="not finite"):
        writer.write_frame(
            2, FrameResult(snakes={"d": SnakeResult(np.array([[np.nan, 1.0], [2, 2], [3, 3], [4, 4]]))})
        )
    after = np.array(shot.layer("solve").QueryTimeSample("/Shot/Snakes/d.fauna:points", 2.0))
    np.testing.assert_array_equal(after, before)


def test_remove_deletes_the_snake_from_every_layer(shot_dir):
    cli.main(["add", str(shot_dir), "--name", "a", "--frame", "1", "--points", "10,10 20,20"])
    cli.main(
        [
            "add",
            str(shot_dir),
            "--name",
            "a",
            "--frame",
            "2",
            "--points",
            "11,10 21,20",
            "--layer",
            "corrections",
        ]
    )
    cli.main(["add", str(shot_dir), "--name", "b", "--frame", "1", "--points", "10,10 20,20"])
    shot = contours_shot.open_shot(shot_dir)
    track_snakes(shot, range(1, 4))
    cli.main(["remove", str(shot_dir), "--name", "a"])
    shot = contours_shot.open_shot(shot_dir)
    assert [p.GetName() for p in S.snake_prims(shot.stage)] == ["b"]
    assert not shot.stage.GetPrimAtPath("/Shot/Snakes/a")


def test_tracked_stage_validates(shot_dir):
    from fauna_usd.stage.validate import validate_stage

    cli.main(["add", str(shot_dir), "--name", "ring", "--frame", "1", "--points", pts_arg(seed())])
    track_snakes(contours_shot.open_shot(shot_dir), range(1, 5))
    shot = contours_shot.open_shot(shot_dir)
    findings = [f for f in validate_stage(shot.stage) if f.severity == "error"]
    assert findings == [], "\n".join(map(str, findings))


def test_snake_verb_as_a_subprocess(shot_dir, tmp_path):
    from conftest import run_cli

    ok = run_cli("snake", "add", shot_dir, "--name", "arm", "--frame", "2", "--points", "10,10 30,12 50,20")
    assert ok.returncode == 0, ok.stderr
    bad = run_cli("snake", "add", shot_dir, "--name", "leg", "--frame", "2", "--points", "10,10 300,12")
    assert bad.returncode == 1
    assert bad.stderr.strip().count("\n") == 0 and "outside the 160x120 plate" in bad.stderr
    listing = run_cli("snake", "list", shot_dir)
    assert "arm: 3 points" in listing.stdout and "leg" not in listing.stdout
    out = tmp_path / "p.json"
    assert run_cli("snake", "points", shot_dir, "--name", "arm", "--json", out).returncode == 0
    assert json.loads(out.read_text()) == {
        "arm": {
            "2": {
                "points": [[10, 10], [30, 12], [50, 20]],
                "visible": [True] * 3,
                "confidence": [1.0] * 3,
                "lost": [False] * 3,
            }
        }
    }
    assert "points" in run_cli("snake", "--help").stdout


def test_read_snake_gives_the_tracker_its_inputs(shot_dir):
    for f in (1, 5, 9):
        cli.main(
            ["add", str(shot_dir), "--name", "s", "--frame", str(f), "--points", f"{10 + f},10 30,12 50,20"]
        )
    shot = contours_shot.open_shot(shot_dir)
    prim = S.find_snake(shot.stage, "s")
    with shot.editing("setup"):
        prim.GetAttribute("fauna:referenceFrames").Set([5, 7, 9])  # 7 has no user points
        prim.GetAttribute("fauna:enabled").Set(False, 3)
        prim.GetAttribute("fauna:enabled").Set(True, 4)
        prim.GetAttribute("fauna:outOfPlane").Set(True)
        prim.GetAttribute("fauna:weight:hue").Set(0.5)
    inp = S.read_snake(prim)
    assert inp.count == 3 and sorted(inp.user) == [1, 5, 9]
    assert inp.reference_frames == [5, 9]
    assert [inp.reference_frame(f) for f in (1, 4, 5, 8, 9, 12)] == [5, 5, 5, 5, 9, 9]
    assert [inp.enabled_at(f) for f in (1, 2, 3, 4, 12)] == [True, True, False, True, True]
    assert inp.out_of_plane and inp.translate and inp.in_plane and inp.params.hue == 0.5
    assert [s.name for s in S.read_snake_inputs(shot.stage)] == ["s"]
    with shot.editing("corrections"):  # a corrections frame with the wrong count
        prim.GetAttribute("fauna:userPoints").Set([(1, 1), (2, 2)], 6)
    with pytest.raises(StageError, match="point counts"):
        S.read_snake(prim)
    assert prep_is_read(shot)


def prep_is_read(shot):
    with shot.editing("setup"):
        shot.plate_prim.GetAttribute("fauna:prep:median").Set(5)
        shot.plate_prim.GetAttribute("fauna:prep:edges").Set("canny")
    st = S.prep_settings(shot.plate_prim)
    assert st.median == 5 and st.edges == "canny" and st.blur_sigma == 1.5
    with shot.editing("setup"):
        shot.plate_prim.GetAttribute("fauna:prep:median").Set(4)
    with pytest.raises(InputError, match="/Shot/Plate: fauna:prep:median"):
        S.prep_settings(shot.plate_prim)
    return True


def test_snap_moves_rough_points_onto_the_edge(shot_dir):
    rough = seed() + np.random.default_rng(4).normal(scale=1.2, size=seed().shape)
    cli.main(["add", str(shot_dir), "--name", "ring", "--frame", "1", "--points", pts_arg(rough)])
    assert cli.main(["snap", str(shot_dir), "--name", "ring", "--frame", "1"]) == 0
    shot = contours_shot.open_shot(shot_dir)
    snapped = S.user_points(S.find_snake(shot.stage, "ring"))[1]
    before = SY.edge_distance(SY.ellipse_at(0, N), rough).mean()
    after = SY.edge_distance(SY.ellipse_at(0, N), snapped).mean()
    assert after < 0.5 and after < 0.5 * before
