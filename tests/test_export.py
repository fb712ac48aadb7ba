"""UsdSkel and BVH hand-off read back by independent readers (UsdSkel.Cache, bvhio)."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from fauna_usd import rotations as rot
from fauna_usd.export.bvh import export_bvh
from fauna_usd.export.usdskel import export_usdskel, joint_paths
from fauna_usd.kinematics import forward_kinematics
from fauna_usd.models import builtin_model


@pytest.fixture(scope="module")
def motion():
    rng = np.random.default_rng(3)
    m = builtin_model("human")
    h = m.hierarchy
    T = 6
    q = rot.from_axis_angle(rng.normal(size=(T, len(h), 3)), rng.uniform(-1.5, 1.5, (T, len(h))))
    q[1::2] *= -1.0  # sign flips must not matter
    tr = h.rest_offsets[0] + rng.normal(size=(T, 3)) * 0.2
    wr, wp = forward_kinematics(h, q, tr - h.rest_offsets[0])
    return m, np.arange(10, 10 + T, dtype=float), tr, q, wp


def test_usdskel_joint_positions_match(tmp_path, motion):
    m, times, tr, q, wp = motion
    out = tmp_path / "skel.usda"
    export_usdskel(m, times, tr, q, out, fps=24)
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0 and stage.HasAuthoredMetadata("metersPerUnit")
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    assert root
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(f"{root.GetPath()}/Skeleton"))
    query = cache.GetSkelQuery(skel)
    assert list(query.GetJointOrder()) == joint_paths(m)
    for k, t in enumerate(times):
        xf = query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(t)))
        pos = np.array([np.array(x)[3, :3] for x in xf])
        np.testing.assert_allclose(pos, wp[k], atol=1e-4)
    anim = UsdSkel.Animation(stage.GetPrimAtPath(f"{skel.GetPath()}/Motion"))
    ts = anim.GetTranslationsAttr().GetTimeSamples()
    assert ts == anim.GetRotationsAttr().GetTimeSamples() == anim.GetScalesAttr().GetTimeSamples()
    assert ts == list(times)
    # Quaternions are unit and sign-continuous frame to frame.
    qs = np.array(
        [
            [
                [r.GetImaginary()[0], r.GetImaginary()[1], r.GetImaginary()[2], r.GetReal()]
                for r in anim.GetRotationsAttr().Get(t)
            ]
            for t in ts
        ]
    )
    assert np.allclose(np.linalg.norm(qs, axis=-1), 1, atol=1e-5)
    assert np.all(np.sum(qs[1:] * qs[:-1], axis=-1) >= 0)
    assert skel.GetRestTransformsAttr().HasAuthoredValue() and skel.GetBindTransformsAttr().HasAuthoredValue()
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == len(m.anatomy)
    for p in meshes:
        assert p.HasAPI(UsdSkel.BindingAPI)
        assert UsdSkel.BindingAPI(p).GetSkeletonRel().GetTargets() == [skel.GetPath()]
    assert skel.GetPrim().HasAPI(UsdSkel.BindingAPI)
    from fauna_usd.stage.validate import usd_findings

    assert [str(f) for f in usd_findings(stage) if f.severity == "error"] == []


def test_usdskel_skinning_moves_meshes_rigidly(tmp_path, motion):
    """Baked skinning puts each ellipsoid mesh where FK puts its segment."""
    m, times, tr, q, wp = motion
    out = tmp_path / "skel.usda"
    export_usdskel(m, times, tr, q, out, fps=24)
    stage = Usd.Stage.Open(str(out))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache.Populate(root, Usd.PrimDefaultPredicate)
    bindings = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    assert len(bindings) == 1
    skinned = bindings[0].GetSkinningTargets()
    assert len(skinned) == len(m.anatomy)
    head = [s for s in skinned if s.GetPrim().GetName() == "head_geo"][0]
    pts0 = np.array(UsdGeom.Mesh(head.GetPrim()).GetPointsAttr().Get())
    query = cache.GetSkelQuery(bindings[0].GetSkeleton())
    t = Usd.TimeCode(times[2])
    xforms = query.ComputeSkinningTransforms(t)
    pts = np.array(pts0, dtype=np.float32).copy()
    from pxr import Vt

    vpts = Vt.Vec3fArray.FromNumpy(pts)
    assert head.ComputeSkinnedPoints(xforms, vpts, t)
    moved = np.array(vpts)
    # The mesh centroid moves with the head segment: centroid - joint is rotated rigidly.
    i = m.hierarchy.index("head")
    wr_rest, wp_rest = forward_kinematics(
        m.hierarchy, np.tile(rot.IDENTITY, (len(m.hierarchy), 1)), np.zeros(3)
    )
    wr_t, wp_t = forward_kinematics(m.hierarchy, q[2], tr[2] - m.hierarchy.rest_offsets[0])
    want = (wr_t[i] @ wr_rest[i].T @ (pts0 - wp_rest[i]).T).T + wp_t[i]
    np.testing.assert_allclose(moved, want, atol=1e-4)


def test_bvh_read_by_bvhio_matches(tmp_path, motion):
    bvhio = pytest.importorskip("bvhio")
    m, times, tr, q, wp = motion
    out = tmp_path / "motion.bvh"
    export_bvh(m, tr, q, out, fps=24)
    root = bvhio.readAsHierarchy(str(out))
    for k in range(len(times)):
        root.loadPose(k)
        pos = {j.Name: np.array(j.PositionWorld) for j, _, _ in root.layout()}
        for i, name in enumerate(m.hierarchy.names):
            np.testing.assert_allclose(pos[name], wp[k, i], atol=1e-4)
