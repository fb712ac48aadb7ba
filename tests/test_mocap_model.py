"""Models and poses from motion skeletons; DeepMimic reader."""

from __future__ import annotations

import numpy as np
import pytest
from mocap_data import data_file
from pxr import Sdf, Usd

from fauna_usd.errors import InputError
from fauna_usd.kinematics import ellipsoid_world, forward_kinematics
from fauna_usd.mocap import (
    joint_name_map,
    joint_positions,
    limb_chain,
    load_motion,
    model_from_motion,
    pose_from_motion,
    read_deepmimic,
    segment_names,
)
from fauna_usd.mocap.motion import end_site_positions
from fauna_usd.stage.model_io import read_model, write_model

FILES = [
    "cmu/01_01.bvh",
    "cmu/131_01.bvh",
    "parser-tests/test_freebvh.bvh",
    "parser-tests/test_mocapbank.bvh",
    "cmu/01_01.amc",
    "cmu/05_02.amc",
    "deepmimic/motions/dog3d_trot.txt",
    "deepmimic/motions/humanoid3d_dance_a.txt",
]


@pytest.mark.parametrize("rel", FILES)
def test_model_fk_reproduces_motion(rel):
    m = load_motion(data_file(rel))
    model = model_from_motion(m, name="creature")
    h = model.hierarchy
    assert len(h) == len(m) and h.names == segment_names(m.names)
    frames = np.unique(np.linspace(0, m.n_frames - 1, 15).astype(int))
    t, q = pose_from_motion(m, frames)
    _, wp = forward_kinematics(h, q, t)
    ref = joint_positions(m, frames, metres=True)
    diff = np.abs(wp - ref).max()
    print(f"{rel}: model FK vs motion joints max {diff:.2g} m; {len(model.anatomy)} ellipsoids")
    assert diff < 1e-6
    # Single-frame form agrees with the batched one.
    t1, q1 = pose_from_motion(m, int(frames[-1]))
    np.testing.assert_array_equal(t1, t[-1])
    # Rest pose is the zero-rotation skeleton; segment axes point at a child or end site.
    rest = forward_kinematics(h, *h.rest_pose()[::-1])[1]
    for i in np.flatnonzero(h.lengths > 0):
        tip = rest[i] + h.axes[i] * h.lengths[i]
        kids = list(h.children(i))
        cands = [rest[k] for k in kids]
        if not np.isnan(m.end_sites[i, 0]):
            cands.append(rest[i] + m.end_sites[i] * m.unit_scale)
        assert min(np.linalg.norm(tip - c) for c in cands) < 1e-9
    # Ellipsoids: one per bone, centred mid-bone, inside a human/dog-sized body.
    a = model.anatomy
    assert np.all(a.radii > 0)
    wr0, wp0 = forward_kinematics(h, q[0], t[0])
    centres, _ = ellipsoid_world(model, wr0, wp0)
    extent = np.ptp(np.concatenate([wp0, centres]), axis=0).max()
    assert 0.3 < extent < 3.0, extent


def test_bone_ellipsoid_geometry():
    m = load_motion(data_file("cmu/01_01.bvh"))
    model = model_from_motion(m, name="cmu01", radius_fraction=0.2, min_radius=0.02)
    h, a = model.hierarchy, model.anatomy
    thigh = h.index("LeftUpLeg")
    e = int(np.flatnonzero(a.segments == thigh)[0])
    bone = m.offsets[m.index("LeftLeg")] * m.unit_scale
    L = np.linalg.norm(bone)
    np.testing.assert_allclose(a.centers[e], bone / 2)
    np.testing.assert_allclose(a.radii[e], [max(0.2 * L, 0.02), L / 2, max(0.2 * L, 0.02)])
    # The ellipsoid's long axis (+Y) points along the bone.
    from fauna_usd import rotations as rot

    np.testing.assert_allclose(rot.rotate(a.orientations[e], [0, 1, 0]), bone / L, atol=1e-12)
    # Zero-length bones (CMU hips children at offset 0) carry no ellipsoid.
    assert h.index("Hips") not in a.segments
    assert 0.4 < L < 0.5  # a human thigh in metres: the CMU unit guess holds


def test_names_sanitised_and_written_to_usd(tmp_path):
    m = load_motion(data_file("parser-tests/test_freebvh.bvh"))
    model = model_from_motion(m, name="mixamo")
    names = model.hierarchy.names
    assert all(Sdf.Path.IsValidIdentifier(n) for n in names)
    mapping = joint_name_map(m)
    assert mapping["mixamorig:LeftHand"] == "mixamorig_LeftHand"
    assert len(set(mapping.values())) == len(m)
    stage = Usd.Stage.CreateNew(str(tmp_path / "model.usda"))
    prim_path = write_model(stage, model).GetPath()
    stage.Save()
    reopened = Usd.Stage.Open(str(tmp_path / "model.usda"))
    back, paths = read_model(reopened.GetPrimAtPath(prim_path))
    assert paths[12].name == "mixamorig_LeftHand"
    assert back.hierarchy.names == names
    np.testing.assert_allclose(back.hierarchy.rest_offsets, model.hierarchy.rest_offsets, atol=1e-6)
    assert segment_names(["a b", "a:b", "1x", ""]) == ("a_b", "a_b_2", "_1x", "joint")


@pytest.mark.parametrize(
    "name, chain",
    [
        ("LeftUpLeg", ("leg", "L")),
        ("LHipJoint", ("leg", "L")),
        ("lfemur", ("leg", "L")),
        ("rhumerus", ("arm", "R")),
        ("Bip01 L Thigh", ("leg", "L")),
        ("thigh_r", ("leg", "R")),
        ("mixamorig:RightHandIndex1", ("arm", "R")),
        ("Spine1", ("spine", "")),
        ("lowerback", ("spine", "")),
        ("Head", ("", "")),
        ("Hips", ("spine", "")),
        ("front_left_knee", ("leg", "FL")),
        ("tail1", ("tail", "")),
    ],
)
def test_limb_chain_names(name, chain):
    assert limb_chain(name) == chain


def test_chains_of_cmu_model():
    m = load_motion(data_file("cmu/131_01.bvh"))
    h = model_from_motion(m, name="walk").hierarchy
    by = {n: c for n, c in zip(m.names, h.chains)}
    assert {by[n] for n in ("LHipJoint", "LeftHip", "LeftKnee", "LeftAnkle", "LeftToe")} == {"legL"}
    assert {by[n] for n in ("RightCollar", "RightElbow", "rhand", "RThumb")} == {"armR"}
    assert by["Hips"] == "" and by["Chest"] == "spine" and by["Head"] == ""


def test_dog_deepmimic():
    m = read_deepmimic(
        data_file("deepmimic/motions/dog3d_trot.txt"), data_file("deepmimic/characters/dog3d.txt")
    )
    assert (m.n_frames, len(m), m.fps, m.unit_scale) == (32, 23, 60.0, 1.0)
    p = joint_positions(m)
    toes = [m.index(n) for n in ("left_toe", "right_toe", "left_finger", "right_finger")]
    spine = m.index("spine1")
    # Quaternions read as (w, x, y, z): the dog stands upright (paws under the spine, near
    # the ground), head ahead of the tail along its travel (+X).
    assert np.all(p[:, toes, 1] < p[:, [spine], 1] - 0.3)
    assert np.all(p[:, toes, 1] > -0.05) and p[:, toes, 1].min() < 0.05
    assert np.all(p[:, m.index("head"), 0] > p[:, m.index("tail1"), 0] + 0.5)
    travel = p[-1, 0] - p[0, 0]
    assert travel[0] > 0.5 and abs(travel[1]) < 0.05
    # Leaf joints get end sites from their bodies, so paws and the head have ellipsoids.
    js, _ = end_site_positions(m)
    assert {m.names[j] for j in js} >= {"left_toe", "right_finger", "head", "tail1"}
    model = model_from_motion(m, name="dog")
    assert {m.index("left_toe"), m.index("head")} <= set(model.anatomy.segments.tolist())
    # The dog stands on its "arms": they are its front legs.
    by = dict(zip(m.names, model.hierarchy.chains))
    assert (by["left_forearm"], by["right_hand"], by["left_leg"], by["right_toe"]) == (
        "legFL",
        "legFR",
        "legHL",
        "legHR",
    )
    assert by["tail0"] == "tail" and by["spine1"] == "spine"


def test_animated_joint_translation_refused(tmp_path):
    from test_mocap_bvh import HAND

    p = tmp_path / "slide.bvh"
    p.write_text(HAND)
    m = load_motion(p, unit_scale=0.01)
    with pytest.raises(
        InputError,
        match=r"slide\.bvh: non-root joints are translated by up "
        r"to 6 file units",
    ):
        pose_from_motion(m, [0, 1])
    # The humans keep arms and legs.
    h = model_from_motion(load_motion(data_file("cmu/01_01.bvh")), name="h").hierarchy
    assert {"armL", "armR", "legL", "legR"} <= set(h.chains)


def test_bad_deepmimic(tmp_path):
    char = data_file("deepmimic/characters/dog3d.txt")
    bad = tmp_path / "dog3d_bad.txt"
    bad.write_text('{"Loop": "wrap", "Frames": [[0.0166, 0, 0, 0, 1, 0, 0, 0]]}')
    with pytest.raises(
        InputError,
        match=r"dog3d_bad\.txt: frames have 8 values, character "
        r"dog3d\.txt needs 84",
    ):
        read_deepmimic(bad, char)
    broken = tmp_path / "dog3d_broken.txt"
    broken.write_text('{"Loop": "wrap",\n "Frames": [[0.1, 2,]\n')
    with pytest.raises(InputError, match=r"dog3d_broken\.txt:2: not a DeepMimic motion"):
        read_deepmimic(broken, char)
    m = load_motion(data_file("cmu/131_01.bvh"))
    with pytest.raises(InputError, match="outside 0..993"):
        pose_from_motion(m, 994)


def test_model_fk_matches_bvhio():
    """The synthetic-shot truth criterion: model FK vs an independent BVH reader."""
    from mocap_data import bvhio_world_positions

    path = data_file("cmu/131_01.bvh")
    m = load_motion(path)
    model = model_from_motion(m, name="walk")
    frames = [1, 400, 993]
    _, ref = bvhio_world_positions(path, frames)
    t, q = pose_from_motion(m, frames)
    wp = forward_kinematics(model.hierarchy, q, t)[1]
    diff = np.abs(wp - ref * m.unit_scale).max()
    print(f"131_01 model FK vs bvhio: max {diff:.2g} m")
    assert diff < 1e-5
