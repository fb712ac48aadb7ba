"""Forward kinematics against UsdGeom.XformCache, quaternions, key interpolation."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from fauna_usd import rotations as rot
from fauna_usd.kinematics import (
    forward_kinematics,
    interpolate_pose,
    interpolate_rotation,
    interpolate_translation,
    to_local,
    to_world,
)
from fauna_usd.models import builtin_model
from fauna_usd.stage.model_io import read_model, write_model, write_poses


def random_quats(rng, shape, max_angle=np.pi):
    axis = rng.normal(size=shape + (3,))
    return rot.from_axis_angle(axis, rng.uniform(-max_angle, max_angle, size=shape))


@pytest.mark.parametrize("name", ["human", "quadruped"])
def test_fk_matches_xform_cache(tmp_path, name):
    rng = np.random.default_rng(7)
    model = builtin_model(name)
    h = model.hierarchy
    stage = Usd.Stage.CreateNew(str(tmp_path / "m.usda"))
    prim = write_model(stage, model, "/Creature")
    _, paths = read_model(prim)
    times = np.array([1.0, 2.0, 5.0, 9.0])
    rots = random_quats(rng, (len(times), len(h)))
    trans = rng.normal(size=(len(times), 3))
    write_poses(stage.GetRootLayer(), paths, times, h.rest_offsets[0] + trans, rots)
    wr, wp = forward_kinematics(h, rots, trans)
    for k, t in enumerate(times):
        cache = UsdGeom.XformCache(Usd.TimeCode(t))
        for i, p in enumerate(paths):
            m = np.array(cache.GetLocalToWorldTransform(stage.GetPrimAtPath(p)))
            # USD matrices act on row vectors: rows 0-2 are the rotated axes, row 3 the origin.
            np.testing.assert_allclose(m[3, :3], wp[k, i], atol=1e-5)
            np.testing.assert_allclose(m[:3, :3].T, wr[k, i], atol=1e-5)
        # Ellipsoids too: their centre is the local origin of the Sphere.
        for e, name_e in enumerate(model.anatomy.names):
            s = model.anatomy.segments[e]
            ep = paths[s].AppendChild(name_e)
            m = np.array(cache.GetLocalToWorldTransform(stage.GetPrimAtPath(ep)))
            want = to_world(wr[k], wp[k], [s], model.anatomy.centers[e : e + 1])[0]
            np.testing.assert_allclose(m[3, :3], want, atol=1e-5)


def test_to_local_inverts_to_world():
    rng = np.random.default_rng(1)
    h = builtin_model("human").hierarchy
    wr, wp = forward_kinematics(h, random_quats(rng, (len(h),)), rng.normal(size=3))
    segs = rng.integers(0, len(h), 50)
    pts = rng.normal(size=(50, 3))
    np.testing.assert_allclose(to_world(wr, wp, segs, to_local(wr, wp, segs, pts)), pts, atol=1e-12)


def test_quaternion_matrix_round_trip_and_euler():
    rng = np.random.default_rng(2)
    q = random_quats(rng, (200,))
    q2 = rot.from_matrix(rot.to_matrix(q))
    assert np.allclose(np.abs(np.sum(q * q2, axis=-1)), 1.0, atol=1e-12)
    e = rng.uniform(-80, 80, size=(100, 3))
    np.testing.assert_allclose(rot.to_euler_xyz(rot.from_euler_xyz(e)), e, atol=1e-9)
    v = rng.normal(size=(200, 3))
    np.testing.assert_allclose(rot.rotate(q, v), np.einsum("nij,nj->ni", rot.to_matrix(q), v))
    np.testing.assert_allclose(rot.to_rotvec(rot.from_rotvec(v * 0.5)), v * 0.5, atol=1e-9)


def test_slerp_is_constant_speed_on_the_short_arc():
    q0 = rot.from_axis_angle([0, 0, 1], 0.0)
    q1 = -rot.from_axis_angle([0, 0, 1], 1.2)  # the sign must not matter
    for t in (0.0, 0.25, 0.5, 1.0):
        q = rot.slerp(q0, q1, t)
        assert rot.angle_between(q0, q) == pytest.approx(1.2 * t, abs=1e-9)


def test_key_interpolation_passes_through_keys_and_holds_outside():
    kt = np.array([0.0, 10.0, 30.0])
    kv = np.array([[0, 0, 0], [1, 2, 0], [3, 0, 1.0]])
    out = interpolate_translation(kt, kv, [-5, 0, 10, 30, 40])
    np.testing.assert_allclose(out, kv[[0, 0, 1, 2, 2]], atol=1e-12)
    mid = interpolate_translation(kt, kv, np.linspace(0, 30, 301))
    assert np.all(np.isfinite(mid)) and np.max(np.abs(np.diff(mid, axis=0))) < 0.05
    kq = rot.from_axis_angle(np.tile([1.0, 0, 0], (2, 1)), [0.0, 1.0])
    q = interpolate_rotation([0, 10], kq, [5])
    assert rot.angle_between(q[0], rot.from_axis_angle([1, 0, 0], 0.5)) < 1e-9
    h = builtin_model("human").hierarchy
    trans, rots = interpolate_pose(h, {h.index("chest"): ([0, 10], kq)}, (kt, kv), [5])
    assert rots.shape == (1, len(h), 4) and np.allclose(rots[0, 0], rot.IDENTITY)
