"""ASF/AMC reader: CMU 01_01 against the same take's BVH, subject 05, bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mocap_data import data_file

from fauna_usd import rotations as rot
from fauna_usd.errors import InputError
from fauna_usd.mocap import joint_positions, load_motion, read_asf_amc, read_bvh

# Acclaim bone name -> the CMU BVH conversion's joint name (same take, same order).
CMU_BVH_NAMES = {
    "root": "Hips",
    "lhipjoint": "LHipJoint",
    "lfemur": "LeftUpLeg",
    "ltibia": "LeftLeg",
    "lfoot": "LeftFoot",
    "ltoes": "LeftToeBase",
    "rhipjoint": "RHipJoint",
    "rfemur": "RightUpLeg",
    "rtibia": "RightLeg",
    "rfoot": "RightFoot",
    "rtoes": "RightToeBase",
    "lowerback": "LowerBack",
    "upperback": "Spine",
    "thorax": "Spine1",
    "lowerneck": "Neck",
    "upperneck": "Neck1",
    "head": "Head",
    "lclavicle": "LeftShoulder",
    "lhumerus": "LeftArm",
    "lradius": "LeftForeArm",
    "lwrist": "LeftHand",
    "lhand": "LeftFingerBase",
    "lfingers": "LFingers",
    "lthumb": "LThumb",
    "rclavicle": "RightShoulder",
    "rhumerus": "RightArm",
    "rradius": "RightForeArm",
    "rwrist": "RightHand",
    "rhand": "RightFingerBase",
    "rfingers": "RFingers",
    "rthumb": "RThumb",
}


@pytest.fixture(scope="module")
def take():
    amc = read_asf_amc(data_file("cmu/01.asf"), data_file("cmu/01_01.amc"))
    bvh = read_bvh(data_file("cmu/01_01.bvh"))
    order = [bvh.index(CMU_BVH_NAMES[n]) for n in amc.names]
    assert order == list(range(len(bvh)))
    return amc, bvh


def test_asf_amc_parse(take):
    amc, bvh = take
    assert (amc.n_frames, len(amc), amc.fps) == (2751, 31, 120.0)
    assert amc.unit_scale == pytest.approx(0.05644, abs=1e-5)  # 0.0254 m / 0.45
    np.testing.assert_array_equal(amc.parents, bvh.parents)
    # First AMC record: root TX TY TZ are the file's values.
    np.testing.assert_allclose(amc.root_positions[0], [9.37216, 17.8693, -17.3198])
    m5 = read_asf_amc(data_file("cmu/05.asf"), data_file("cmu/05_02.amc"))
    assert (m5.n_frames, len(m5)) == (1123, 31)
    assert np.all(np.isfinite(joint_positions(m5, [0, 500, 1122])))


def test_amc_rotations_match_bvh(take):
    """BVH frame k+1 is AMC record k (BVH frame 0 is the converter's T-pose)."""
    amc, bvh = take
    frames = np.arange(0, amc.n_frames, 25)
    ang = np.degrees(rot.angle_between(amc.rotations[frames], bvh.rotations[frames + 1]))
    pos = np.abs(amc.root_positions[frames] - bvh.root_positions[frames + 1]).max()
    print(
        f"01_01 AMC vs BVH: local rotations differ by <= {ang.max():.3g} deg, "
        f"root positions by <= {pos:.3g} units"
    )
    assert ang.max() < 1e-3 and pos < 1e-3  # the BVH is written to 4 decimals
    # The frame pairing is not off by one: the neighbouring frame is far off.
    assert np.degrees(rot.angle_between(amc.rotations[frames[1:]], bvh.rotations[frames[1:]])).max() > 0.1


def test_amc_joint_positions_match_bvh(take):
    amc, bvh = take
    frames = np.arange(0, amc.n_frames, 25)
    ref = joint_positions(bvh, frames + 1)
    # The converter attached the children of branching bones (thorax -> neck and
    # clavicles, wrist -> hand and thumb) at the branching bone's start instead of its
    # end (ASF semantics); every other offset agrees.
    doff = np.linalg.norm(amc.offsets - bvh.offsets, axis=1)
    moved = sorted(amc.names[i] for i in np.flatnonzero(doff > 1e-3))
    assert moved == sorted(["lowerneck", "lclavicle", "rclavicle", "lhand", "lthumb", "rhand", "rthumb"])
    for i in np.flatnonzero(doff > 1e-3):
        assert np.linalg.norm(bvh.offsets[i]) == 0
        siblings = np.flatnonzero(amc.parents == amc.parents[i])
        assert len(siblings) > 1  # a branching bone's children share its tip
        np.testing.assert_allclose(amc.offsets[siblings], amc.offsets[[i] * len(siblings)])
    same_chain = [
        i for i in range(len(amc)) if not any(doff[j] > 1e-3 for j in _ancestors_and_self(amc.parents, i))
    ]
    d_own = np.linalg.norm(joint_positions(amc, frames) - ref, axis=-1)
    d_same = np.linalg.norm(
        joint_positions(dataclasses.replace(amc, offsets=bvh.offsets), frames) - ref, axis=-1
    )
    print(
        f"01_01 AMC vs BVH joint positions: legs+spine ({len(same_chain)} joints) "
        f"<= {d_own[:, same_chain].max():.3g} units; all joints with the BVH's offsets "
        f"<= {d_same.max():.3g} units ({d_same.max() * amc.unit_scale * 1e6:.2f} um); "
        f"all joints with ASF offsets <= {d_own.max():.3g} units "
        f"({d_own.max() * amc.unit_scale:.3f} m)"
    )
    assert d_own[:, same_chain].max() < 1e-3
    assert d_same.max() < 1e-3
    assert d_own.max() > 0.5  # the skeleton difference is real, not hidden


def _ancestors_and_self(parents, i):
    while i >= 0:
        yield i
        i = parents[i]


def test_load_motion_finds_cmu_skeleton():
    m = load_motion(data_file("cmu/05_02.amc"))
    assert m.source.endswith("05.asf + " + str(data_file("cmu/05_02.amc")))


ASF = """:version 1.10
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name femur
     direction 0 -1 0
     length 2
     axis 0 0 90 XYZ
    dof rx rz
  end
  begin
     id 2
     name tibia
     direction 0 -1 0
     length 3
     axis 0 0 0 XYZ
    dof rx
  end
:hierarchy
  begin
    root femur
    femur tibia
  end
"""

AMC = """:FULLY-SPECIFIED
# a comment
:DEGREES
1
root 1 2 3 0 0 0
femur 90 0
tibia 0
2
root 0 0 0 0 90 0
femur 0 0
tibia 90
"""


def test_hand_derived_asf(tmp_path):
    asf = tmp_path / "s.asf"
    amc = tmp_path / "s_01.amc"
    asf.write_text(ASF)
    amc.write_text(AMC)
    m = load_motion(amc)
    assert m.names == ("root", "femur", "tibia")
    _, p = m.names, joint_positions(m)
    # Frame 0: femur's local X axis is world Y after its axis Rz(90) (C); rx 90 is a
    # rotation about world Y, which leaves the bone (0,-2,0) unchanged; tibia at (1,0,3).
    np.testing.assert_allclose(p[0], [[1, 2, 3], [1, 2, 3], [1, 0, 3]], atol=1e-12)
    # Frame 1: root Ry(90) leaves -Y; tibia rx 90 rotates nothing visible at its start.
    np.testing.assert_allclose(p[1], [[0, 0, 0], [0, 0, 0], [0, -2, 0]], atol=1e-12)
    from fauna_usd.mocap.motion import end_site_positions

    _, ends = end_site_positions(m, [1])
    # tibia (0,-3,0) rotated by Rx(90) (C = identity): -Y -> -Z; root Ry(90): -Z -> -X.
    np.testing.assert_allclose(ends[0, 0], [-3, -2, 0], atol=1e-12)


def test_bad_amc(tmp_path):
    asf = tmp_path / "s.asf"
    asf.write_text(ASF)
    cases = {
        "count.amc": (
            AMC.replace("femur 90 0", "femur 90"),
            r"count\.amc:6: joint 'femur' has 1 values, the ASF declares 2 dof",
        ),
        "unknown.amc": (
            AMC.replace("tibia 0", "fibula 0"),
            r"unknown\.amc:7: joint 'fibula' is not in the ASF",
        ),
        "cut.amc": (AMC[: AMC.index("tibia 90")], r"cut\.amc: last frame lacks joints \['tibia'\]"),
        "nan.amc": (AMC.replace("femur 90 0", "femur 90 x"), r"nan\.amc:6: a value of 'femur'"),
    }
    for name, (text, pattern) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(InputError, match=pattern):
            read_asf_amc(asf, tmp_path / name)
    bad_asf = tmp_path / "bad.asf"
    bad_asf.write_text(ASF.replace("axis 0 0 90 XYZ", "axis 0 0 XYZ"))
    with pytest.raises(InputError, match=r"bad\.asf:17: axis needs 3 angles"):
        read_asf_amc(bad_asf, tmp_path / "count.amc")
    with pytest.raises(InputError, match=r"s_02\.amc: no skeleton given and none found"):
        (tmp_path / "other").mkdir()
        (tmp_path / "other" / "s_02.amc").write_text(AMC)
        load_motion(tmp_path / "other" / "s_02.amc")
