"""Synthetic shots: truth against independent readers of the motion files, validity, no leak."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from mocap_data import bvhio_world_positions, data_file
from pxr import Usd

from fauna_usd import rotations as rot
from fauna_usd.errors import InputError
from fauna_usd.images import read_image
from fauna_usd.mocap import load_motion
from fauna_usd.stage.model_io import find_model_prim, read_model, read_poses
from fauna_usd.stage.shot import Shot, anchors_path
from fauna_usd.stage.sparse import sparse_samples
from fauna_usd.stage.synth_io import read_truth_info
from fauna_usd.stage.validate import validate_stage
from fauna_usd.synth import fk_root, synth, view_quaternion


def errors_of(stage) -> list:
    return [f for f in validate_stage(stage) if f.severity == "error"]


def truth_world(truth_path: Path):
    stage = Usd.Stage.Open(str(truth_path))
    model, paths = read_model(find_model_prim(stage))
    frames = list(range(int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode()) + 1))
    tr, q = read_poses(stage, paths, frames)
    wr, wp = fk_root(model, tr, q)
    return model, frames, wr, wp


def layer_texts(shot_dir: Path) -> str:
    return "\n".join(p.read_text() for p in sorted(shot_dir.glob("*.usda")) if p.name != "truth.usda")


def test_synth_bvh_truth_matches_bvhio(tmp_path):
    path = data_file("cmu/01_01.bvh")
    out = tmp_path / "jump"
    proc = run_cli(
        "synth",
        "--motion",
        path,
        "--out",
        out,
        "--start",
        40,
        "--count",
        9,
        "--step",
        7,
        "--size",
        "160x120",
        "--keys-every",
        4,
        "--view",
        "side",
        "--snake-every",
        2,
    )
    assert proc.returncode == 0, proc.stderr
    info = read_truth_info(out / "truth.usda")
    assert (info["sourceFile"], info["start"], info["step"], info["view"]) == ("01_01.bvh", 40, 7, "side")
    model, frames, wr, wp = truth_world(out / "truth.usda")
    assert frames == list(range(1, 10))
    mframes = 40 + 7 * np.arange(9)
    names, ref = bvhio_world_positions(path, mframes)
    motion = load_motion(path)
    assert list(names) == list(motion.names)
    want = rot.rotate(view_quaternion(90.0), ref * info["scale"]) + np.array(info["offset"])
    err = np.abs(wp - want).max()
    print(f"01_01 truth vs bvhio: max |diff| = {err:.3g} m over {len(frames)} frames")
    assert err < 1e-4
    # The camera looks down -Z with motion Z to the right in the side view: the
    # forward jumps (motion Z) run across the plate.
    assert np.ptp(wp[:, 0, 0]) > 5 * np.ptp(wp[:, 0, 2])

    shot = Shot.open(out)
    assert errors_of(shot.stage) == []
    assert (shot.plane.width, shot.plane.height, list(shot.frames)) == (160, 120, frames)
    assert shot.fps == pytest.approx(120.0 / 7)
    img = read_image(shot.frame_path(1))
    assert img.shape == (120, 160, 3)
    assert np.abs(img - read_image(shot.frame_path(9))).mean() > 0.005  # the figure moves
    # Every joint (and so the figure) is inside the plate at every frame.
    px = shot.plane.world_to_pixels(wp)
    assert np.all(shot.plane.contains(px))
    # Keys at 1, 5, 9 hold the true pose; snakes have user points at the key frames and
    # the odd frames (--snake-every 2), anchors only at the key frames.
    root = shot.stage.GetPrimAtPath(shot.segment_paths[0])
    keys = sparse_samples(root.GetAttribute("fauna:keyTranslation"))
    assert sorted(keys) == [1.0, 5.0, 9.0]
    np.testing.assert_allclose(np.array(keys[5.0]), wp[4, 0], atol=1e-5)
    snakes = shot.snake_prims()
    assert len(snakes) >= 4
    for s in snakes:
        user = sparse_samples(s.GetAttribute("fauna:userPoints"))
        assert set(user) <= {1.0, 3.0, 5.0, 7.0, 9.0} and 1.0 in user
        assert len({len(v) for v in user.values()}) == 1  # same points every frame
        anchors = shot.stage.GetPrimAtPath(anchors_path(s.GetName()))
        assert sorted(sparse_samples(anchors.GetAttribute("fauna:positions"))) == [1.0, 5.0, 9.0]
        assert s.GetAttribute("fauna:segment").Get() == s.GetName()
    # No trace of the motion file in the shot's layers.
    text = layer_texts(out)
    assert "01_01" not in text and not re.search(r"\.bvh", text, re.I)


# --- an independent Acclaim ASF/AMC forward kinematics (only for this test) -----------


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _xyz(deg):
    """Acclaim "XYZ" rotation (x applied first): Rz @ Ry @ Rx."""
    a = np.radians(deg)
    return _rz(a[2]) @ _ry(a[1]) @ _rx(a[0])


def acclaim_bone_starts(asf: Path, amc: Path, frames) -> tuple[list, np.ndarray, float]:
    """Bone start points (root: its position) per frame, file units, and metres per unit.

    From the Acclaim definitions: a bone's local rotation is ``C M C^-1`` (C its
    ``axis`` rotation, M its DOF rotation applied in XYZ order), composed down the
    hierarchy; a bone ends ``length * direction`` (rest, world-aligned) past its start.
    """
    text = asf.read_text()
    length_unit = float(re.search(r"^\s*length\s+([\d.]+)", text, re.M).group(1))
    assert re.search(r"^\s*axis\s+XYZ", text.split(":bonedata")[0], re.M)
    bones = {}
    for block in text.split(":bonedata")[1].split(":hierarchy")[0].split("begin")[1:]:
        b = {}
        for line in block.splitlines():
            t = line.split()
            if t and t[0] in ("name", "direction", "length", "axis", "dof"):
                b[t[0]] = t[1:]
        assert b["axis"][3] == "XYZ"
        bones[b["name"][0]] = dict(
            dir=np.array(b["direction"], float),
            len=float(b["length"][0]),
            C=_xyz(np.array(b["axis"][:3], float)),
            dof=b.get("dof", []),
        )
    children = {}
    for line in text.split(":hierarchy")[1].split("begin")[1].split("end")[0].splitlines():
        t = line.split()
        if t:
            children[t[0]] = t[1:]
    records, cur = [], None
    for line in amc.read_text().splitlines():
        t = line.split()
        if not t or line.startswith(("#", ":")):
            continue
        if len(t) == 1 and t[0].isdigit():
            cur = {}
            records.append(cur)
        elif cur is not None:
            cur[t[0]] = np.array(t[1:], float)
    order = []
    out = []
    for f in frames:
        rec = records[f]
        starts = {}
        root = rec["root"]
        g = {"root": _xyz(root[3:6])}
        ends = {"root": root[:3]}
        starts["root"] = root[:3]
        stack = list(children.get("root", []))
        while stack:
            name = stack.pop(0)
            parent = next(p for p, cs in children.items() if name in cs)
            b = bones[name]
            ang = np.zeros(3)
            for k, d in enumerate(b["dof"]):
                ang["xyz".index(d[1])] = rec[name][k]
            g[name] = g[parent] @ b["C"] @ _xyz(ang) @ b["C"].T
            starts[name] = ends[parent]
            ends[name] = ends[parent] + g[name] @ (b["len"] * b["dir"])
            stack.extend(children.get(name, []))
        order = list(starts)
        out.append([starts[n] for n in order])
    return order, np.array(out), 0.0254 / length_unit


def test_independent_acclaim_fk_matches_bvh_of_same_take():
    """The test's own ASF/AMC FK agrees with bvhio on the same take's BVH (01_01)."""
    frames = np.array([0, 700, 1500])
    order, pos, _ = acclaim_bone_starts(data_file("cmu/01.asf"), data_file("cmu/01_01.amc"), frames)
    names, ref = bvhio_world_positions(data_file("cmu/01_01.bvh"), frames + 1)
    # Compare the joints the BVH converter did not move: it re-attached the neck and
    # clavicles (and everything below them) at the thorax's start (see the AMC reader's
    # test), so root, legs and spine only.
    pairs = {
        "root": "Hips",
        "lfemur": "LeftUpLeg",
        "ltibia": "LeftLeg",
        "lfoot": "LeftFoot",
        "ltoes": "LeftToeBase",
        "rfemur": "RightUpLeg",
        "rtibia": "RightLeg",
        "rfoot": "RightFoot",
        "lowerback": "LowerBack",
        "upperback": "Spine",
        "thorax": "Spine1",
    }
    a = pos[:, [order.index(k) for k in pairs]]
    b = ref[:, [names.index(v) for v in pairs.values()]]
    err = np.abs(a - b).max()
    print(f"test's Acclaim FK vs bvhio on 01_01: max |diff| = {err:.3g} file units")
    assert err < 2e-3  # the BVH is written with 4 decimals


def test_synth_asf_amc_truth_matches_independent_fk(tmp_path):
    asf, amc = data_file("cmu/05.asf"), data_file("cmu/05_02.amc")
    out = tmp_path / "dance"
    proc = run_cli(
        "synth",
        "--motion",
        amc,
        "--skeleton",
        asf,
        "--out",
        out,
        "--start",
        100,
        "--count",
        8,
        "--step",
        30,
        "--size",
        "160x120",
        "--keys-every",
        7,
    )
    assert proc.returncode == 0, proc.stderr
    info = read_truth_info(out / "truth.usda")
    assert info["sourceFile"] == "05.asf + 05_02.amc" and info["view"] == "front"
    model, frames, wr, wp = truth_world(out / "truth.usda")
    order, pos, scale = acclaim_bone_starts(asf, amc, 100 + 30 * np.arange(8))
    assert info["scale"] == pytest.approx(scale, rel=1e-9)
    idx = [order.index(n) for n in model.hierarchy.names]
    want = pos[:, idx] * scale + np.array(info["offset"])  # front view: no rotation
    err = np.abs(wp - want).max()
    print(f"05_02 truth vs the test's Acclaim FK: max |diff| = {err:.3g} m")
    assert err < 1e-4
    shot = Shot.open(out)
    assert errors_of(shot.stage) == []
    text = layer_texts(out)
    assert "05_02" not in text and ".asf" not in text.lower() and ".amc" not in text.lower()


def test_synth_refuses_existing_and_bad_values(tmp_path):
    motion = load_motion(data_file("cmu/01_01.bvh"))
    out = tmp_path / "s"
    out.mkdir()
    (out / "corrections.usda").write_text("#usda 1.0\n")
    with pytest.raises(InputError, match="already exists"):
        synth(motion, out, count=2)
    with pytest.raises(InputError, match="--count"):
        synth(motion, tmp_path / "t", start=2700, count=100)
    with pytest.raises(InputError, match="--view"):
        synth(motion, tmp_path / "t", count=2, view="top")
    proc = run_cli("synth", "--motion", tmp_path / "nope.bvh", "--out", tmp_path / "u")
    assert proc.returncode == 1 and "nope.bvh" in proc.stderr
    # --force rebuilds and keeps the user's corrections.
    synth(motion, out, start=1, count=2, size=(64, 48), snakes="none", force=True)
    assert (out / "corrections.usda").read_text() == "#usda 1.0\n"
    assert (out / "plates" / "f.0002.png").is_file()
