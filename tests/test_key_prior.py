"""The keys as a prior of the solve (fauna_usd.solve.KeyPrior, TrackOptions.key_prior).

One behaviour a test: the prior's closed-form pull (no evidence: the keys; much evidence: the
points), the twist the plate does not show follows the keys, and end to end the default track
beats key interpolation on 3D joint position by a margin and is not worse on joint angles, on
a motion generated here (always run) and on a CMU take (skipped without ../shared).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_cli
from mocap_data import data_file

from fauna_usd import rotations as rot
from fauna_usd.errors import InputError
from fauna_usd.kinematics import Hierarchy, forward_kinematics
from fauna_usd.solve import KeyPrior, SolveOptions, solve_frame


def _chain():
    """Root at the origin with one 1-unit segment along +X, "own" influence, no limits."""
    return Hierarchy(
        names=["root", "arm"],
        parents=np.array([-1, 0]),
        rest_offsets=np.array([[0.0, 0, 0], [1.0, 0, 0]]),
        axes=np.array([[1.0, 0, 0], [1.0, 0, 0]]),
        lengths=np.array([1.0, 1.0]),
        influence=["own", "own"],
    )


def _solve_arm(n_points: int, weight: float, target_deg: float = 40.0, key_deg: float = 0.0):
    """Points along the arm seen turned by ``target_deg`` about Z; key at ``key_deg``."""
    h = _chain()
    q = np.tile([0.0, 0, 0, 1], (2, 1))
    x = np.linspace(1.2, 2.0, n_points)
    local = np.column_stack([x - 1.0, np.zeros(n_points), np.zeros(n_points)])
    a = np.radians(target_deg)
    tgt = np.column_stack([1.0 + (x - 1.0) * np.cos(a), (x - 1.0) * np.sin(a)])
    key = q.copy()
    key[1] = rot.from_rotvec(np.array([0, 0, np.radians(key_deg)]))
    prior = None if weight is None else KeyPrior(key, np.zeros(3), weight=weight, translation_weight=0.0)
    res = solve_frame(
        h,
        q,
        np.zeros(3),
        np.ones(n_points, int),
        local,
        tgt,
        translate=False,
        options=SolveOptions(robust=None),
        prior=prior,
    )
    return np.degrees(rot.to_rotvec(res.rotations[1])[2])


def test_prior_share_falls_as_the_evidence_rises():
    free = _solve_arm(10, None)
    assert free == pytest.approx(40.0, abs=1e-3)
    few, many = _solve_arm(2, 1.0), _solve_arm(40, 1.0)
    # A weighted mean of angles: the prior's share is w L^2 / (w L^2 + sum r^2).
    assert 0.0 < few < many < 40.0
    assert many > 36.0 and few < 30.0
    # Without evidence weight (prior 0) the points decide; a huge prior: the key.
    assert _solve_arm(10, 0.0) == pytest.approx(40.0, abs=1e-3)
    assert _solve_arm(10, 1e6) == pytest.approx(0.0, abs=0.05)


def test_twist_follows_the_keys():
    """An arm pointing toward the viewer turned in the plate keeps the key's twist about its
    axis (a turn about Z of an axis near Z would otherwise be mostly twist)."""
    h = _chain()
    q = np.tile([0.0, 0, 0, 1], (2, 1))
    # the arm points mostly along +Z (toward the viewer), slightly right
    q[1] = rot.from_rotvec(np.array([0, -np.radians(80), 0]))
    key = q.copy()
    wr, wp = forward_kinematics(h, q, np.zeros(3))
    local = np.array([[0.5, 0.0, 0.0], [1.0, 0.0, 0.0]])
    pts = np.einsum("ij,kj->ki", wr[1], local) + wp[1]
    # the points are seen turned 30 degrees about Z around the joint
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    tgt = np.column_stack([c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]])
    res = solve_frame(
        h,
        q,
        np.zeros(3),
        np.array([1, 1]),
        local,
        tgt,
        translate=False,
        options=SolveOptions(robust=None),
        prior=KeyPrior(key, np.zeros(3), weight=1e-6, translation_weight=0.0),
    )
    sw = rot.to_matrix(res.rotations[1])
    k = rot.to_matrix(key[1])
    ax_new, ax_key = sw @ [1.0, 0, 0], k @ [1.0, 0, 0]
    # the turn from the key to the solve is a pure swing: its axis is normal to the segment
    rel = rot.to_rotvec(rot.from_matrix(sw @ k.T))
    assert abs(np.dot(rel, ax_key)) < 1e-6 * max(np.linalg.norm(rel), 1e-12) + 1e-9
    assert np.degrees(np.arccos(np.clip(ax_new @ ax_key, -1, 1))) > 1.0


def test_key_prior_rejects_bad_weights():
    with pytest.raises(InputError, match="weight"):
        KeyPrior(np.zeros((2, 4)), np.zeros(3), weight=-1.0)
    with pytest.raises(InputError, match="translation_weight"):
        KeyPrior(np.zeros((2, 4)), np.zeros(3), translation_weight=float("nan"))


# --- end to end ----------------------------------------------------------------------------
#: Joints of the generated motion: (name, parent, offset (cm)).
_JOINTS = [
    ("Hips", None, (0, 0, 0)),
    ("Spine", "Hips", (0, 10, 0)),
    ("Neck", "Spine", (0, 45, 0)),
    ("Head", "Neck", (0, 10, 0)),
    ("LeftArm", "Spine", (18, 40, 0)),
    ("LeftForeArm", "LeftArm", (28, 0, 0)),
    ("LeftHand", "LeftForeArm", (25, 0, 0)),
    ("RightArm", "Spine", (-18, 40, 0)),
    ("RightForeArm", "RightArm", (-28, 0, 0)),
    ("RightHand", "RightForeArm", (-25, 0, 0)),
    ("LeftUpLeg", "Hips", (10, -5, 0)),
    ("LeftLeg", "LeftUpLeg", (0, -42, 0)),
    ("LeftFoot", "LeftLeg", (0, -40, 0)),
    ("RightUpLeg", "Hips", (-10, -5, 0)),
    ("RightLeg", "RightUpLeg", (0, -42, 0)),
    ("RightFoot", "RightLeg", (0, -40, 0)),
]


def _write_bvh(path, n: int = 61, fps: float = 30.0) -> None:
    """A jumping-jack-like motion (ZXY channels, cm): arms and legs swing in the plate with
    some turn out of it, the hips bob and sway at periods unlike the key spacing."""
    kids = {j[0]: [k[0] for k in _JOINTS if k[1] == j[0]] for j in _JOINTS}
    lines = ["HIERARCHY"]

    def emit(name, depth):
        _, parent, off = next(j for j in _JOINTS if j[0] == name)
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {off[0]} {off[1]} {off[2]}")
        ch = "6 Xposition Yposition Zposition" if parent is None else "3"
        lines.append(f"{pad}  CHANNELS {ch} Zrotation Xrotation Yrotation")
        if kids[name]:
            for k in kids[name]:
                emit(k, depth + 1)
        else:
            lines.append(f"{pad}  End Site")
            lines.append(pad + "  {")
            lines.append(f"{pad}    OFFSET 0 -5 0")
            lines.append(pad + "  }")
        lines.append(pad + "}")

    emit("Hips", 0)
    lines += ["MOTION", f"Frames: {n}", f"Frame Time: {1.0 / fps:.6f}"]
    t = np.arange(n) / fps
    for k in range(n):
        s = np.sin(2 * np.pi * 0.9 * t[k])
        c2 = np.sin(2 * np.pi * 1.3 * t[k] + 0.4)
        vals = {j[0]: [0.0, 0.0, 0.0] for j in _JOINTS}  # Z, X, Y degrees
        vals["LeftArm"] = [-30 + 55 * s, 20 * c2, 15 * s]
        vals["RightArm"] = [30 - 55 * s, -20 * c2, -15 * s]
        vals["LeftForeArm"] = [10 + 35 * c2, 0, 25 * s]
        vals["RightForeArm"] = [-10 - 35 * c2, 0, -25 * s]
        vals["LeftUpLeg"] = [12 + 14 * s, 10 * c2, 0]
        vals["RightUpLeg"] = [-12 - 14 * s, -10 * c2, 0]
        vals["LeftLeg"] = [0, 25 + 20 * c2, 0]
        vals["RightLeg"] = [0, 25 - 20 * c2, 0]
        vals["Spine"] = [6 * c2, 8 * s, 10 * c2]
        vals["Head"] = [8 * s, 0, 15 * c2]
        root = [25 * np.sin(2 * np.pi * 0.45 * t[k]), 95 + 12 * np.abs(s), 10 * c2]
        row = root + [v for j in _JOINTS for v in vals[j[0]]]
        lines.append(" ".join(f"{v:.4f}" for v in row))
    path.write_text("\n".join(lines) + "\n")


def _track_vs_keys(tmp_path, motion_args, count, keys_every, size="320x240"):
    shot = tmp_path / "shot"
    run_cli(
        "synth",
        *motion_args,
        "--out",
        shot,
        "--count",
        count,
        "--keys-every",
        keys_every,
        "--snakes",
        "auto",
        "--size",
        size,
        check=True,
    )
    run_cli("track", shot, check=True)
    run_cli("eval", shot, "--truth", shot / "truth.usda", "--json", tmp_path / "e.json", check=True)
    r = json.loads((tmp_path / "e.json").read_text())
    return r["track"]["overall"], r["keys"]["overall"]


def test_default_track_beats_the_keys_on_generated_motion(tmp_path):
    bvh = tmp_path / "jacks.bvh"
    _write_bvh(bvh)
    t, k = _track_vs_keys(tmp_path, ["--motion", bvh], 61, 20)
    print(
        f"\ngenerated: track {t['position_mm']:.1f} mm {t['angle_deg']:.2f} deg; keys "
        f"{k['position_mm']:.1f} mm {k['angle_deg']:.2f} deg"
    )
    assert t["position_mm"] < 0.9 * k["position_mm"]
    assert t["angle_deg"] <= 1.02 * k["angle_deg"]


def test_default_track_beats_the_keys_on_a_cmu_take(tmp_path):
    """CMU 131_01, 61 frames at 30 fps, a key every 30 (the benchmark's first two intervals).

    The angle tolerance is the gap that is left to issue 15's target (no worse than the keys),
    measured on the full take (``benchmarks/mocap_accuracy.py``): the test fails if it widens.
    """
    bvh = data_file("cmu/131_01.bvh")
    t, k = _track_vs_keys(tmp_path, ["--motion", bvh, "--step", "4"], 61, 30)
    print(
        f"\n131_01: track {t['position_mm']:.1f} mm {t['angle_deg']:.2f} deg; keys "
        f"{k['position_mm']:.1f} mm {k['angle_deg']:.2f} deg"
    )
    assert t["position_mm"] < 0.95 * k["position_mm"]
    assert t["angle_deg"] <= 1.10 * k["angle_deg"]


# --- the keys' expected error from the frame's evidence (key_turn_from_evidence) ------------
def test_key_error_from_evidence_is_the_turn_the_points_show():
    from fauna_usd.solve import key_turn_from_evidence

    h = _chain()
    keys = np.tile([0.0, 0, 0, 1], (2, 1))
    pulled = np.array([False, True])
    theta = np.radians(20.0)
    pose = (np.zeros(3), keys.copy())
    pose[1][1] = rot.from_rotvec(np.array([0, 0, theta]))
    quiet = np.zeros(2), np.ones(2)
    # The tip of the unit arm is 2 sin(theta / 2) from the key's on the plate.
    got = key_turn_from_evidence(h, pose, keys, pulled, *quiet)
    assert got == pytest.approx((2 * np.sin(theta / 2)) ** 2)
    assert key_turn_from_evidence(h, (np.zeros(3), keys), keys, pulled, *quiet) == pytest.approx(0.0)
    # What the points' own error explains (misfit^2 over their count) is taken off.
    noisy = key_turn_from_evidence(h, pose, keys, pulled, np.array([0.0, 0.02]), np.array([0.0, 5.0]))
    assert noisy == pytest.approx(got - 0.02 / 5)
    # A turn out of the plate that keeps the tip's plate position shows nothing; no segment: 0.
    flip = (np.zeros(3), keys.copy())
    flip[1][1] = rot.from_rotvec(np.array([np.pi, 0, 0]))  # about the arm's own axis
    assert key_turn_from_evidence(h, flip, keys, pulled, *quiet) == pytest.approx(0.0, abs=1e-12)
    assert key_turn_from_evidence(h, pose, keys, np.zeros(2, bool), *quiet) == 0.0


def test_key_error_from_evidence_leaves_out_the_largest_of_three_or_more():
    from fauna_usd.solve import key_turn_from_evidence

    h = Hierarchy(
        names=["root", "a", "b", "c"],
        parents=np.array([-1, 0, 0, 0]),
        rest_offsets=np.zeros((4, 3)),
        axes=np.tile([1.0, 0, 0], (4, 1)),
        lengths=np.ones(4),
        influence=["own"] * 4,
    )
    keys = np.tile([0.0, 0, 0, 1], (4, 1))
    turns = np.radians([0.0, 10.0, 20.0, 90.0])  # the 90 degrees: one snake off its edge
    pose = np.array([rot.from_rotvec([0, 0, a]) for a in turns])
    quiet = np.zeros(4), np.ones(4)
    each = (2 * np.sin(turns / 2)) ** 2
    pulled = np.array([False, True, True, True])
    got = key_turn_from_evidence(h, (np.zeros(3), pose), keys, pulled, *quiet)
    assert got == pytest.approx(np.mean(each[1:3]))
    two = np.array([False, True, False, True])
    assert key_turn_from_evidence(h, (np.zeros(3), pose), keys, two, *quiet) == pytest.approx(
        np.mean(each[[1, 3]])
    )


# --- the keys' expected error beyond the first and last keys (KeyPoses.beyond_scales) -------
def test_key_error_grows_beyond_the_keys_as_a_random_walk():
    from fauna_usd.prediction import KeyPoses

    h = _chain()
    q = np.tile([0.0, 0, 0, 1], (2, 1))
    keys = KeyPoses(h, {1: (np.array([11, 41]), q)}, (np.array([11]), np.zeros((1, 3))))
    # Between the keys and up to a quarter of a second beyond them: unchanged.
    for f in (11, 26, 41, 48):
        g, gt = keys.beyond_scales(f, 30.0)
        assert g[1] == 1.0
    # Two seconds after the last key: variance 4 a = 8 times; the unkeyed root segment: 1.
    g, gt = keys.beyond_scales(101, 30.0)
    assert g == pytest.approx([1.0, 8.0])
    assert gt == pytest.approx(4 * 90 / 30)  # the root translation's only key is at 11
    assert keys.beyond_scales(1, 30.0)[0][1] == pytest.approx(4 * 10 / 30)  # before the first
    assert keys.beyond_scales(101, 60.0)[0][1] == pytest.approx(4.0)  # the same frames at 60 fps


def test_tracks_recorded_before_the_growth_resume_without_it():
    from fauna_usd.track_options import TrackOptions

    old = TrackOptions().record()
    del old["keyPriorBeyond"], old["keyPriorEvidence"]
    resumed = TrackOptions().with_record(old)
    assert resumed.key_prior_beyond is False and resumed.key_prior_evidence is False
    assert TrackOptions().key_prior_beyond is True and TrackOptions().key_prior_evidence is False


def test_the_track_weakens_a_held_key_pose_with_the_time_since_it(tmp_path):
    """The dancer sample is keyed at frame 1 only (30 fps): the track's key prior is the plain
    weight within a quarter of a second of that key, and three seconds later a twelfth of it
    (variance 4 a); with ``key_prior_beyond`` off, the plain weight everywhere."""
    import shutil
    from pathlib import Path

    from fauna_usd.stage.shot import Shot
    from fauna_usd.stage.track_inputs import read_track_inputs
    from fauna_usd.track_options import TrackOptions, TrackSummary
    from fauna_usd.track_state import TrackState

    shot_dir = tmp_path / "dancer"
    shutil.copytree(Path(__file__).resolve().parents[1] / "sample_stages" / "dancer", shot_dir)
    shot = Shot.open(shot_dir)
    inputs = read_track_inputs(shot)
    assert inputs.fps == 30.0

    def prior(beyond, f):
        options = TrackOptions(occlusion="none", key_prior_beyond=beyond)
        return TrackState(inputs, shot, options, None, TrackSummary())._prior(f)

    keyed = np.array(sorted(inputs.rotation_keys))
    assert len(keyed) > 0
    near, far = prior(True, 8), prior(True, 91)
    assert np.all(np.asarray(near.weight) == 1.0) and near.translation_weight == 1.0
    assert np.asarray(far.weight)[keyed] == pytest.approx(1.0 / 12.0)
    if inputs.translation_keys is not None:
        assert far.translation_weight == pytest.approx(1.0 / 12.0)
    off = prior(False, 91)
    assert np.all(np.asarray(off.weight) == 1.0) and off.translation_weight == 1.0
