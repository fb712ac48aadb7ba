"""Honest synthetic shots: a body with other proportions than the model, a perspective lens."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run_cli
from mocap_data import data_file
from pxr import Usd

from fauna_usd.images import read_image
from fauna_usd.mocap import load_motion, model_from_motion
from fauna_usd.proportions import mirror_pairs
from fauna_usd.stage.model_io import find_model_prim, read_model
from fauna_usd.stage.shot import Shot
from fauna_usd.stage.synth_io import read_truth_info

SYNTH = ("--start", 40, "--count", 4, "--step", 5, "--size", "160x120", "--keys-every", 3)


def _truth_model(shot_dir):
    stage = Usd.Stage.Open(str(shot_dir / "truth.usda"))
    return read_model(find_model_prim(stage))[0]


def test_synth_proportions_truth_has_the_scaled_body(tmp_path):
    path = data_file("cmu/01_01.bvh")
    out = tmp_path / "prop"
    run_cli("synth", "--motion", path, "--out", out, *SYNTH, "--proportions", 0.1, "--seed", 3, check=True)
    info = read_truth_info(out / "truth.usda")
    length, width = np.array(info["lengthScales"]), np.array(info["widthScales"])
    assert info["proportions"] == pytest.approx(0.1)
    assert np.all(np.abs(length - 1) <= 0.1 + 1e-12) and np.std(length) > 0.02
    base = model_from_motion(load_motion(path), name="creature")
    h0 = base.hierarchy
    for i, j in mirror_pairs(h0.names).items():
        assert length[i] == length[j] and width[i] == width[j]
    # the tracker gets the unscaled model; the truth is the body
    shot_model = Shot.open(out).model
    np.testing.assert_allclose(shot_model.hierarchy.rest_offsets, h0.rest_offsets, atol=1e-6)
    truth = _truth_model(out)
    np.testing.assert_allclose(truth.hierarchy.lengths, h0.lengths * length, rtol=1e-5, atol=1e-7)
    for k in range(1, len(h0)):
        p, o = h0.parents[k], h0.rest_offsets[k]
        a = h0.axes[p]
        want = width[p] * o + (length[p] - width[p]) * a * (a @ o)
        np.testing.assert_allclose(truth.hierarchy.rest_offsets[k], want, atol=1e-6)
    # eval compares against the body: the keys (true rotations, unscaled model) are off now
    proc = run_cli("eval", out, "--truth", out / "truth.usda", check=True)
    keys = next(line for line in proc.stdout.splitlines() if line.startswith("keys"))
    assert float(keys.split("position")[1].split()[0]) > 5.0, keys


def test_synth_perspective_renders_differently_and_tracks(tmp_path):
    path = data_file("cmu/01_01.bvh")
    ortho, persp = tmp_path / "ortho", tmp_path / "persp"
    run_cli("synth", "--motion", path, "--out", ortho, *SYNTH, check=True)
    run_cli("synth", "--motion", path, "--out", persp, *SYNTH, "--perspective", 35, check=True)
    a = read_image(ortho / "plates" / "f.0001.png")
    b = read_image(persp / "plates" / "f.0001.png")
    diff = np.abs(a - b).max(axis=-1) > 0.1
    assert diff.mean() > 0.005, diff.mean()  # the body moved on the plate
    assert diff.mean() < 0.2  # same shot, same background
    assert read_truth_info(persp / "truth.usda")["perspectiveMm"] == 35.0
    assert "orthographic" in (persp / "setup.usda").read_text()  # the shot's camera stays
    proc = run_cli("track", persp)
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("eval", persp, "--truth", persp / "truth.usda", check=True)
    assert proc.stdout.startswith("track")


def test_synth_refuses_bad_honest_values(tmp_path):
    path = data_file("cmu/01_01.bvh")
    for args, msg in ((["--proportions", 1.5], "--proportions"), (["--perspective", -35], "--perspective")):
        proc = run_cli("synth", "--motion", path, "--out", tmp_path / "bad", *SYNTH, *args)
        assert proc.returncode == 1 and msg in proc.stderr, proc.stderr


def test_model_fit_recovers_known_proportions(tmp_path):
    """model --fit on a body with known proportions: the scales come back within a few percent."""
    from fauna_usd.stage.model_io import segment_prims
    from fauna_usd.stage.proportions_io import read_scales

    path = data_file("cmu/01_01.bvh")
    out = tmp_path / "fit"
    run_cli(
        "synth",
        "--motion",
        path,
        "--out",
        out,
        "--start",
        40,
        "--count",
        1,
        "--size",
        "320x240",
        "--proportions",
        0.1,
        "--seed",
        11,
        check=True,
    )
    info = read_truth_info(out / "truth.usda")
    true_l, true_w = np.array(info["lengthScales"]), np.array(info["widthScales"])
    before = run_cli("eval", out, "--truth", out / "truth.usda", check=True).stdout
    proc = run_cli("model", out, "--fit", 1, "--reanchor", check=True)
    assert "outline residual rms" in proc.stdout and "anchors at frame 1" in proc.stdout
    sh = Shot.open(out)
    length, width = read_scales(segment_prims(sh.model_prim))
    h = sh.model.hierarchy
    snaked = [h.index(p.GetName()) for p in sh.snake_prims()]
    assert len(snaked) >= 8
    err_l, err_w = np.abs(length - true_l)[snaked], np.abs(width - true_w)[snaked]
    print(
        f"fit vs truth on {len(snaked)} segments with snakes: length mean {err_l.mean():.4f} "
        f"max {err_l.max():.4f}, width mean {err_w.mean():.4f} max {err_w.max():.4f}; "
        f"unfitted mean {np.abs(1 - true_l)[snaked].mean():.4f} / "
        f"{np.abs(1 - true_w)[snaked].mean():.4f}"
    )
    # widths are a few pixels here (a shin ~8 px), the snake points on 0.25 px steps
    assert err_l.mean() < 0.02 and err_w.mean() < 0.03
    assert err_l.max() < 0.08 and err_w.max() < 0.08
    assert err_l.mean() < 0.5 * np.abs(1 - true_l)[snaked].mean()
    assert err_w.mean() < 0.5 * np.abs(1 - true_w)[snaked].mean()
    # the keyed model's joints are nearer the truth with the fitted proportions
    after = run_cli("eval", out, "--truth", out / "truth.usda", check=True).stdout

    def keys_mm(text):
        line = next(x for x in text.splitlines() if x.startswith("keys"))
        return float(line.split("position")[1].split()[0])

    assert keys_mm(after) < 0.5 * keys_mm(before), (before, after)
