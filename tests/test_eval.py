"""fauna-usd eval: known errors written into solve.usda come back as figures."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_cli
from mocap_data import data_file
from pxr import Usd

from fauna_usd import rotations as rot
from fauna_usd.evaluate import pose_errors
from fauna_usd.mocap import load_motion
from fauna_usd.projection import ImagePlane
from fauna_usd.stage.model_io import find_model_prim, read_model, read_poses, write_poses
from fauna_usd.stage.shot import Shot
from fauna_usd.synth import synth


@pytest.fixture(scope="module")
def shot_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "shot"
    synth(
        load_motion(data_file("cmu/01_01.bvh")),
        out,
        start=200,
        count=10,
        step=6,
        size=(160, 120),
        keys_every=9,
        snakes="none",
    )
    return out


def truth_poses(shot_dir):
    stage = Usd.Stage.Open(str(shot_dir / "truth.usda"))
    _, paths = read_model(find_model_prim(stage))
    return read_poses(stage, paths, range(1, 11))


def write_solve(shot_dir, frames, root_x, rots):
    shot = Shot.open(shot_dir)
    layer = shot.layer("solve")
    for prim in list(layer.rootPrims):
        del layer.rootPrims[prim.name]
    write_poses(layer, shot.segment_paths, frames, root_x, rots)
    shot.save("solve")


def test_eval_known_translation_and_rotation(shot_dir, tmp_path):
    tr, q = truth_poses(shot_dir)
    frames = np.arange(2, 9)
    d = np.array([0.03, -0.04, 0.12])  # metres: |d| = 130 mm, |d_xy| = 50 mm
    write_solve(shot_dir, frames, tr[frames - 1] + d, q[frames - 1])
    out = tmp_path / "r.json"
    proc = run_cli(
        "eval", shot_dir, "--truth", shot_dir / "truth.usda", "--json", out, "--plot", tmp_path / "r.png"
    )
    assert proc.returncode == 0, proc.stderr
    print(proc.stdout)
    r = json.loads(out.read_text())
    upp = Shot.open(shot_dir).plane.units_per_pixel
    t = r["track"]
    assert t["frames"] == frames.tolist()
    assert t["overall"]["position_mm"] == pytest.approx(130.0, abs=1e-3)
    assert t["overall"]["angle_deg"] == pytest.approx(0.0, abs=0.05)  # float32 quaternions
    assert t["overall"]["pixels"] == pytest.approx(0.05 / upp, rel=1e-5)
    assert (tmp_path / "r.png").stat().st_size > 1000
    # Keys at 1 and 10 only: exact there, worse in between; evaluated on the solved frames.
    k = r["keys"]
    assert k["frames"] == frames.tolist() and k["overall"]["position_mm"] > 1.0

    # A rotation of the root by 7 degrees turns every segment by 7 degrees.
    turn = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.radians(7.0))
    q2 = q.copy()
    q2[:, 0] = rot.multiply(np.broadcast_to(turn, q2[:, 0].shape), q2[:, 0])
    write_solve(shot_dir, range(1, 11), tr, q2)
    run_cli("eval", shot_dir, "--truth", shot_dir / "truth.usda", "--json", out, check=True)
    r = json.loads(out.read_text())
    ang = np.array(list(r["track"]["per_joint"]["angle_deg"].values()))
    np.testing.assert_allclose(ang, 7.0, atol=0.01)
    assert r["track"]["per_joint"]["position_mm"][r["joints"][0]] < 1e-3  # root stays
    assert r["keys"]["per_frame"]["position_mm"][0] < 1e-3  # key frame 1 exact
    assert r["keys"]["per_frame"]["position_mm"][-1] < 1e-3  # key frame 10 exact
    assert max(r["keys"]["per_frame"]["position_mm"][1:-1]) > 1.0


def test_eval_without_solve_reports_keys_only(tmp_path):
    out = tmp_path / "s"
    synth(load_motion(data_file("cmu/01_01.bvh")), out, start=1, count=3, size=(64, 48), snakes="none")
    proc = run_cli("eval", out, "--truth", out / "truth.usda", "--json", tmp_path / "r.json")
    assert proc.returncode == 0, proc.stderr
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["track"] is None and r["keys"]["frames"] == [1, 2, 3]
    assert "no solved frames" in proc.stdout
    proc = run_cli("eval", out, "--truth", tmp_path / "missing.usda")
    assert proc.returncode == 1 and "missing.usda" in proc.stderr


def test_pose_errors_units():
    plane = ImagePlane(100, 100, 0.02)
    wr = np.tile(np.eye(3), (2, 3, 1, 1))
    wp = np.zeros((2, 3, 3))
    wp2 = wp.copy()
    wp2[1, 2] = [0.3, 0.4, 0.0]
    e = pose_errors(wr, wp2, wr, wp, plane, meters_per_unit=0.01)  # centimetre stage
    assert e["position_mm"][1, 2] == pytest.approx(5.0)  # 0.5 cm
    assert e["pixels"][1, 2] == pytest.approx(25.0)  # 0.5 / 0.02
    assert e["position_mm"].sum() == pytest.approx(5.0)


def test_eval_reports_filtered_curves(shot_dir, tmp_path):
    """After fauna-usd filter, eval measures the filtered curves too (what export --filtered hands off)."""
    tr, q = truth_poses(shot_dir)
    frames = np.arange(1, 11)
    jitter = np.where(frames % 2 == 0, 1.0, -1.0)[:, None] * np.array([0.05, 0.0, 0.0])  # +-50 mm
    write_solve(shot_dir, frames, tr + jitter, q)
    out = tmp_path / "r.json"
    proc = run_cli("eval", shot_dir, "--truth", shot_dir / "truth.usda", "--json", out, check=True)
    r = json.loads(out.read_text())
    lines = lambda text: [ln.split()[0] for ln in text.splitlines() if ln.strip()]
    assert r["filtered"] is None and "filtered" not in lines(proc.stdout)
    assert r["track"]["overall"]["position_mm"] == pytest.approx(50.0, abs=1e-3)
    run_cli("filter", shot_dir, "--mean", "3", check=True)
    proc = run_cli("eval", shot_dir, "--truth", shot_dir / "truth.usda", "--json", out, check=True)
    r = json.loads(out.read_text())
    assert "filtered" in lines(proc.stdout) and "mean" in r["filter"]
    # The raw curves still jitter by 50 mm; the 3-frame mean leaves a third of it in the
    # interior frames (plus what it smooths off the true motion).
    assert r["track"]["overall"]["position_mm"] == pytest.approx(50.0, abs=1e-3)
    inner = r["filtered"]["per_frame"]["position_mm"][1:-1]
    assert max(inner) < 0.5 * 50.0
    assert r["filtered"]["frames"] == frames.tolist()
    # Frames tracked again after the filter (track --frames clears their filtered samples):
    # the filtered curves no longer cover the solve, and eval says so instead of measuring them.
    shot = Shot.open(shot_dir)
    layer = shot.layer("solve")
    for p in shot.segment_paths:
        layer.EraseTimeSample(p.AppendProperty("fauna:filtered:orient"), 5.0)
    shot.save("solve")
    proc = run_cli("eval", shot_dir, "--truth", shot_dir / "truth.usda", "--json", out, check=True)
    r = json.loads(out.read_text())
    assert r["filtered"] is None and r["filter"] == "stale" and "stale" in proc.stdout
