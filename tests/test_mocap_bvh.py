"""BVH reader: real files against bvhio, hand-derived answers, bad input."""

from __future__ import annotations

import time

import numpy as np
import pytest
from mocap_data import bvhio_world_positions, data_file

from fauna_usd.errors import InputError
from fauna_usd.mocap import joint_positions, load_motion, read_bvh
from fauna_usd.mocap.motion import end_site_positions

ALL_BVH = [
    "cmu/01_01.bvh",
    "cmu/131_01.bvh",
    "parser-tests/test_freebvh.bvh",
    "parser-tests/test_mocapbank.bvh",
]
EXPECTED = {  # frames, joints, fps, metres per unit: from the data README and the headers
    "cmu/01_01.bvh": (2752, 31, 120.0, 0.0254 / 0.45),
    "cmu/131_01.bvh": (994, 31, 120.0, 0.0254 / 0.45),
    "parser-tests/test_freebvh.bvh": (69, 55, 30.0, 0.01),
    "parser-tests/test_mocapbank.bvh": (455, 19, 30.0, 0.01),
}


@pytest.mark.parametrize("rel", ALL_BVH)
def test_real_bvh_parse(rel):
    m = read_bvh(data_file(rel))
    frames, joints, fps, scale = EXPECTED[rel]
    assert (m.n_frames, len(m), m.fps) == (frames, joints, fps)
    assert m.unit_scale == pytest.approx(scale), m.unit_note
    assert m.rotations.shape == (frames, joints, 4)
    np.testing.assert_allclose(np.linalg.norm(m.rotations, axis=-1), 1.0, atol=1e-12)
    assert m.translations is None  # only the root has position channels in these files
    if "freebvh" in rel:
        assert m.names[0] == "mixamorig:Hips"
        assert all(n.startswith("mixamorig:") for n in m.names)


@pytest.mark.parametrize("rel", ALL_BVH)
def test_bvh_joint_positions_match_bvhio(rel):
    path = data_file(rel)
    m = read_bvh(path)
    frames = np.unique(np.linspace(0, m.n_frames - 1, 9).astype(int))
    names, ref = bvhio_world_positions(path, frames)
    assert names == list(m.names)
    ours = joint_positions(m, frames)
    diff = np.abs(ours - ref).max()
    print(f"{rel}: max |ours - bvhio| = {diff:.3g} file units over frames {frames.tolist()}")
    # bvhio computes in float32 (PyGLM); 1e-4 file units is 0.6 um (CMU) / 1 um (cm).
    assert diff < 1e-4
    assert np.abs(ours).max() > 10.0  # not a degenerate comparison


def test_read_speed_01_01():
    path = data_file("cmu/01_01.bvh")
    t0 = time.perf_counter()
    m = read_bvh(path)
    t1 = time.perf_counter()
    joint_positions(m)
    t2 = time.perf_counter()
    print(f"01_01.bvh ({m.n_frames} frames): read {t1 - t0:.3f} s, FK of all frames {t2 - t1:.3f} s")


def _write(tmp_path, text, name="clip.bvh"):
    p = tmp_path / name
    p.write_text(text)
    return p


HAND = """HIERARCHY
ROOT Bip01 Pelvis {
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT rig:Bip01 L Thigh
  {
    OFFSET 0 0 2
    CHANNELS 3 Xrotation Zrotation Yrotation
    End Site
    {
      OFFSET 0 -3 0
    }
  }
  JOINT Spine
  {
    OFFSET 0 1 0
    CHANNELS 4 Yposition Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames:\t2
Frame Time:\t0.04
10 20 30 0 0 0 0 0 0 5 0 0 0
0 0 0 90 0 0 0 90 0 7 90 0 0
"""


def test_hand_derived_positions(tmp_path):
    m = read_bvh(_write(tmp_path, HAND), unit_scale=0.01)
    assert m.names == ("Bip01 Pelvis", "rig:Bip01 L Thigh", "Spine")
    assert m.fps == 25.0 and m.unit_scale == 0.01 and m.unit_note == "given by the caller"
    p = joint_positions(m)
    # Frame 0: no rotation; root at its position channels; Spine's Y position channel
    # replaces its offset's Y.
    np.testing.assert_allclose(p[0], [[10, 20, 30], [10, 20, 32], [10, 25, 30]], atol=1e-12)
    # Frame 1: root Ry(90) maps +Z to +X, +Y stays; Spine Y offset becomes 7.
    np.testing.assert_allclose(p[1], [[0, 0, 0], [2, 0, 0], [0, 7, 0]], atol=1e-12)
    js, ends = end_site_positions(m, [1])
    # Thigh: Xrotation 0, Zrotation 90 (Rx Rz Ry order): local -Y tip -> Rz(90) -> +X;
    # then root Ry(90): +X -> -Z.  Spine: Rz(90) of +Y -> -X, root Ry(90): -X -> +Z.
    np.testing.assert_allclose(ends[0], [[2, 0, -3], [0, 7, 1]], atol=1e-12)
    assert m.translations is not None
    np.testing.assert_allclose(joint_positions(m, [1], metres=True), p[1:] * 0.01)


def test_rotation_order_matters(tmp_path):
    """The same three angles in ZXY and XYZ order give different poses, as derived."""
    body = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 3 %s
  JOINT Tip
  {
    OFFSET 0 1 0
    CHANNELS 0
  }
}
MOTION
Frames: 1
Frame Time: 0.5
90 90 0
"""
    zx = read_bvh(_write(tmp_path, body % "Zrotation Xrotation Yrotation", "a.bvh"), unit_scale=1)
    xz = read_bvh(_write(tmp_path, body % "Xrotation Zrotation Yrotation", "b.bvh"), unit_scale=1)
    # Rz(90) Rx(90) (0,1,0): Rx(90) -> (0,0,1); Rz(90) keeps it -> (0,0,1).
    np.testing.assert_allclose(joint_positions(zx)[0, 1], [0, 0, 1], atol=1e-12)
    # Rx(90) Rz(90) (0,1,0): Rz(90) -> (-1,0,0); Rx(90) keeps it -> (-1,0,0).
    np.testing.assert_allclose(joint_positions(xz)[0, 1], [-1, 0, 0], atol=1e-12)


def test_crlf_and_tabs_match(tmp_path):
    src = data_file("parser-tests/test_mocapbank.bvh")
    a = read_bvh(src)
    text = src.read_bytes().replace(b"\r\n", b"\n").replace(b"  ", b"\t")
    b = read_bvh(_write(tmp_path, text.decode(), "lf.bvh"))
    np.testing.assert_array_equal(a.rotations, b.rotations)
    np.testing.assert_array_equal(a.root_positions, b.root_positions)


def test_truncated_file(tmp_path):
    text = data_file("cmu/131_01.bvh").read_text()
    cut = _write(tmp_path, text[: len(text) // 2], "cut.bvh")
    with pytest.raises(InputError, match=r"cut\.bvh:\d+: frame \d+ has \d+ values"):
        read_bvh(cut)
    lines = text.splitlines()
    short = _write(tmp_path, "\n".join(lines[:-10]) + "\n", "short.bvh")
    with pytest.raises(InputError, match=r"short\.bvh: Frames: 994 but only 984"):
        read_bvh(short)
    header_only = _write(tmp_path, text[: text.index("MOTION") - 40], "head.bvh")
    with pytest.raises(InputError, match=r"head\.bvh: no MOTION section"):
        read_bvh(header_only)


def test_wrong_channel_count(tmp_path):
    bad = HAND.replace("CHANNELS 3 Xrotation Zrotation Yrotation", "CHANNELS 3 Xrotation Zrotation")
    line = HAND.splitlines().index("    CHANNELS 3 Xrotation Zrotation Yrotation") + 1
    with pytest.raises(InputError, match=rf"clip\.bvh:{line}: CHANNELS says 3 channels but names 2"):
        read_bvh(_write(tmp_path, bad))
    extra = HAND.replace("5 0 0 0\n", "5 0 0 0 1\n")
    line = HAND.splitlines().index("10 20 30 0 0 0 0 0 0 5 0 0 0") + 1
    with pytest.raises(
        InputError,
        match=rf"clip\.bvh:{line}: frame 0 has 14 values, the hierarchy "
        r"declares 13",
    ):
        read_bvh(_write(tmp_path, extra))
    unknown = HAND.replace("Xrotation Zrotation Yrotation", "Xrotation Zrotation Wrotation")
    line = HAND.splitlines().index("    CHANNELS 3 Xrotation Zrotation Yrotation") + 1
    with pytest.raises(InputError, match=rf"clip\.bvh:{line}: unknown channel 'Wrotation'"):
        read_bvh(_write(tmp_path, unknown))


def test_missing_and_unknown_suffix(tmp_path):
    with pytest.raises(InputError, match=r"nothere\.bvh: cannot read"):
        read_bvh(tmp_path / "nothere.bvh")
    odd = _write(tmp_path, "hello", "clip.fbx")
    with pytest.raises(InputError, match=r"clip\.fbx: unknown motion file suffix '\.fbx'"):
        load_motion(odd)
