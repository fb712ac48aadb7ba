"""Segment proportions: the stretch (pure numpy), the opinions on a real shot, the CLI."""

import hashlib

import numpy as np
import pytest
from conftest import run_cli, write_plates

from fauna_usd import rotations as rot
from fauna_usd.errors import InputError
from fauna_usd.kinematics import ellipsoid_world, forward_kinematics
from fauna_usd.models import builtin_model
from fauna_usd.proportions import mirror_name, mirror_pairs, random_proportions, scale_model


def _ellipsoid_points(model, e, n=400, seed=0):
    """Points on ellipsoid ``e`` in its segment frame."""
    a = model.anatomy
    u = np.random.default_rng(seed).normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return (rot.to_matrix(a.orientations[e]) @ (u * a.radii[e]).T).T + a.centers[e]


def test_scale_one_is_the_same_model():
    m = builtin_model("human")
    assert scale_model(m, 1.0, 1.0) is m


def test_length_scale_moves_children_and_keeps_pose_meaning():
    m = builtin_model("human")
    h = m.hierarchy
    i = h.index("thighL")
    length = np.ones(len(h))
    length[i] = 1.25
    s = scale_model(m, length)
    k = h.index("shinL")
    # the knee sits 25 % farther along the thigh; nothing else moves
    np.testing.assert_allclose(s.hierarchy.rest_offsets[k], 1.25 * h.rest_offsets[k], atol=1e-12)
    others = [j for j in range(len(h)) if h.parents[j] != i]
    np.testing.assert_array_equal(s.hierarchy.rest_offsets[others], h.rest_offsets[others])
    assert s.hierarchy.lengths[i] == pytest.approx(1.25 * h.lengths[i])
    rng = np.random.default_rng(1)
    q = rot.from_axis_angle(rng.normal(size=(len(h), 3)), rng.uniform(-1, 1, len(h)))
    _, wp0 = forward_kinematics(h, q, np.zeros(3))
    wr, wp = forward_kinematics(s.hierarchy, q, np.zeros(3))
    hip = wp0[i]
    np.testing.assert_allclose(wp[k] - hip, 1.25 * (wp0[k] - hip), atol=1e-12)


def test_ellipsoids_are_the_stretched_ones():
    """Every ellipsoid of the scaled model is the image of the old one under S (also off-axis ones)."""
    m = builtin_model("quadruped")
    h, a = m.hierarchy, m.anatomy
    rng = np.random.default_rng(2)
    length, width = rng.uniform(0.7, 1.4, len(h)), rng.uniform(0.7, 1.4, len(h))
    s = scale_model(m, length, width)
    for e in range(len(a)):
        seg = a.segments[e]
        ax = h.axes[seg]
        S = width[seg] * np.eye(3) + (length[seg] - width[seg]) * np.outer(ax, ax)
        pts = _ellipsoid_points(m, e) @ S.T
        # the stretched points lie on the new ellipsoid: |D^-1 O^T (p - c)| = 1
        o = rot.to_matrix(s.anatomy.orientations[e])
        q = ((pts - s.anatomy.centers[e]) @ o) / s.anatomy.radii[e]
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)


def test_bad_scale_is_refused():
    m = builtin_model("human")
    with pytest.raises(InputError, match="outside"):
        scale_model(m, 0.0)


@pytest.mark.parametrize(
    "name, other",
    [
        ("LeftUpLeg", "RightUpLeg"),
        ("LHipJoint", "RHipJoint"),
        ("thighL", "thighR"),
        ("lfemur", "rfemur"),
        ("foot_l", "foot_r"),
        ("LThumb", "RThumb"),
        ("LowerBack", None),
        ("Spine1", None),
        ("pelvis", None),
    ],
)
def test_mirror_names(name, other):
    assert mirror_name(name) == other


def test_random_proportions_symmetric_and_bounded():
    names = builtin_model("human").hierarchy.names
    length, width = random_proportions(names, 0.1, seed=4)
    assert np.all(np.abs(length - 1) <= 0.1) and np.all(np.abs(width - 1) <= 0.1)
    pairs = mirror_pairs(names)
    assert pairs[names.index("thighL")] == names.index("thighR")
    for i, j in pairs.items():
        assert length[i] == length[j] and width[i] == width[j]
    assert np.std(length) > 0.01


@pytest.fixture
def shot(tmp_path):
    write_plates(tmp_path / "plates", 4, size=(96, 72))
    run_cli("ingest", tmp_path / "plates" / "f.####.png", "--out", tmp_path / "sh", check=True)
    run_cli("key", tmp_path / "sh", "--frame", 1, check=True)
    return tmp_path / "sh"


def _md5(path):
    return hashlib.md5(path.read_bytes()).hexdigest()


def test_cli_scale_authors_sparse_opinions_and_readers_see_them(shot):
    from fauna_usd.stage.model_io import read_model
    from fauna_usd.stage.shot import Shot

    asset = _md5(shot / "model.usda")
    run_cli("model", shot, "--segment", "thighL", "--scale", "1.2", check=True)
    run_cli("model", shot, "--segment", "upperArmR", "--scale", "1.05,0.9", check=True)
    setup = (shot / "setup.usda").read_text()
    assert "uniform float fauna:lengthScale = 1.2" in setup
    assert setup.count("fauna:lengthScale") == 2 and setup.count("fauna:widthScale") == 1
    assert _md5(shot / "model.usda") == asset  # the asset is never touched
    sh = Shot.open(shot)
    base = read_model(sh.model_prim, proportions=False)[0]
    h, h0 = sh.model.hierarchy, base.hierarchy
    i = h.index("thighL")
    assert h.lengths[i] == pytest.approx(1.2 * h0.lengths[i], rel=1e-6)
    np.testing.assert_allclose(
        h.rest_offsets[h.index("shinL")], 1.2 * h0.rest_offsets[h.index("shinL")], rtol=1e-6
    )
    j = h.index("upperArmR")
    e = list(sh.model.anatomy.segments).index(j)
    ax = h0.axes[j]
    r0, r1 = base.anatomy.radii[e], sh.model.anatomy.radii[e]
    along = np.argmax(np.abs(rot.to_matrix(base.anatomy.orientations[e]).T @ ax))
    np.testing.assert_allclose(r1[along], 1.05 * r0[along], rtol=1e-6)
    np.testing.assert_allclose(np.delete(r1, along), 0.9 * np.delete(r0, along), rtol=1e-6)
    # length only: the width stays as set before
    run_cli("model", shot, "--segment", "upperArmR", "--scale", "1.1", check=True)
    out = run_cli("model", shot, "--show", check=True).stdout
    row = next(line for line in out.splitlines() if line.startswith("upperArmR"))
    assert row.split()[1:3] == ["1.100", "0.900"] and "setup.usda" in row


def test_cli_all_scales_whole_creature(shot):
    from fauna_usd.stage.model_io import read_model
    from fauna_usd.stage.shot import Shot

    run_cli("model", shot, "--all", "--scale", "1.1,1.1", check=True)
    sh = Shot.open(shot)
    base = read_model(sh.model_prim, proportions=False)[0]
    q = np.tile(rot.IDENTITY, (len(base.hierarchy), 1))
    _, wp0 = forward_kinematics(base.hierarchy, q, np.zeros(3))
    _, wp = forward_kinematics(sh.model.hierarchy, q, np.zeros(3))
    np.testing.assert_allclose(wp - wp[0], 1.1 * (wp0 - wp0[0]), atol=1e-6)
    np.testing.assert_allclose(sh.model.anatomy.radii, 1.1 * base.anatomy.radii, rtol=1e-5)
    c0, _ = ellipsoid_world(base, *forward_kinematics(base.hierarchy, q, np.zeros(3)))
    assert len(c0) == len(sh.model.anatomy)


def test_cli_scale_goes_to_corrections_after_a_track_and_reanchors(shot):
    from fauna_usd.stage.model_io import write_poses
    from fauna_usd.stage.shot import Shot

    run_cli("snake", "add", shot, "--frame", 1, "--name", "legL", "--points", "50,40 50,50 50,60", check=True)
    run_cli("anchor", shot, "--frame", 1, check=True)
    sh = Shot.open(shot)  # a solved frame, as a track leaves it
    n = len(sh.segment_paths)
    write_poses(sh.layer("solve"), sh.segment_paths, [2], np.zeros((1, 3)), np.tile(rot.IDENTITY, (1, n, 1)))
    sh.save("solve")
    setup = (shot / "setup.usda").read_text()
    proc = run_cli("model", shot, "--segment", "thighL", "--scale", "1.3", check=True)
    assert "corrections.usda" in proc.stdout and "anchors at frames 1" in proc.stdout
    assert (shot / "setup.usda").read_text() == setup
    assert "fauna:lengthScale = 1.3" in (shot / "corrections.usda").read_text()
    proc = run_cli("model", shot, "--segment", "thighL", "--scale", "1.3", "--reanchor", check=True)
    assert "anchors at frame 1" in proc.stdout
    assert "fauna:positions" in (shot / "corrections.usda").read_text()


def test_cli_scale_errors(shot):
    for args, msg in (
        (["--segment", "tail", "--scale", "1.1"], "unknown segment"),
        (["--segment", "thighL", "--scale", "big"], "expected L or L,W"),
        (["--scale", "1.1"], "--segment S or --all"),
        (["--all", "--scale", "20"], "outside"),
    ):
        proc = run_cli("model", shot, *args)
        assert proc.returncode == 1 and msg in proc.stderr, (args, proc.stderr)


def test_exports_carry_the_scaled_lengths(shot, tmp_path):
    """export --skel / --bvh joint positions are the scaled model's forward kinematics."""
    from pxr import Usd, UsdGeom, UsdSkel

    from fauna_usd.mocap import joint_positions, read_bvh
    from fauna_usd.stage.model_io import write_poses
    from fauna_usd.stage.shot import Shot

    run_cli("model", shot, "--segment", "thighL", "--scale", "1.3,0.8", check=True)
    run_cli("model", shot, "--segment", "chest", "--scale", "0.8,1.2", check=True)
    sh = Shot.open(shot)
    h = sh.model.hierarchy
    rng = np.random.default_rng(5)
    frames = [1, 2, 3]
    q = rot.from_axis_angle(rng.normal(size=(3, len(h), 3)), rng.uniform(-1, 1, (3, len(h))))
    tr = h.rest_offsets[0] + rng.normal(size=(3, 3)) * 0.1
    write_poses(sh.layer("solve"), sh.segment_paths, frames, tr, q)
    sh.save("solve")
    _, want = forward_kinematics(h, q, tr - h.rest_offsets[0])
    _, unscaled = forward_kinematics(builtin_model("human").hierarchy, q, tr - h.rest_offsets[0])
    assert np.abs(want - unscaled).max() > 0.05  # the scales matter here
    skel, bvh = tmp_path / "out.usda", tmp_path / "out.bvh"
    run_cli("export", shot, "--skel", skel, "--bvh", bvh, check=True)
    stage = Usd.Stage.Open(str(skel))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache.Populate(root, Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath(f"{root.GetPath()}/Skeleton")))
    for k, f in enumerate(frames):
        xf = query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(f)))
        np.testing.assert_allclose([np.array(x)[3, :3] for x in xf], want[k], atol=1e-4)
    motion = read_bvh(bvh)
    assert list(motion.names) == list(h.names)
    np.testing.assert_allclose(joint_positions(motion), want, atol=1e-4)


def test_cli_units_per_pixel_keeps_keys_and_setup(shot):
    """The plate's scale changes in place: keys, snakes, anchors stay (re-ingest lost the keys)."""
    from fauna_usd.stage.keys import read_key_poses
    from fauna_usd.stage.shot import Shot
    from fauna_usd.stage.snakes import find_snake, user_points

    run_cli("key", shot, "--frame", 3, "--translate", "0.2,0.1,0", check=True)
    run_cli("key", shot, "--frame", 3, "--segment", "upperArmL", "--rotate", "0,0,-40", check=True)
    run_cli("snake", "add", shot, "--frame", 1, "--name", "legL", "--points", "50,40 50,50 50,60", check=True)
    run_cli("anchor", shot, "--frame", 1, check=True)
    before = Shot.open(shot)
    old_upp = before.plane.units_per_pixel
    rk0, tk0 = read_key_poses(before.stage, before.segment_paths)
    px0 = before.plane.world_to_pixels(tk0[1])
    pts0 = user_points(find_snake(before.stage, "legL"))
    asset = _md5(shot / "model.usda")
    proc = run_cli("model", shot, "--units-per-pixel", 2 * old_upp, check=True)
    assert "x2" in proc.stdout
    after = Shot.open(shot)
    assert after.plane.units_per_pixel == pytest.approx(2 * old_upp)
    rk, tk = read_key_poses(after.stage, after.segment_paths)
    assert sorted(rk) == sorted(rk0)
    for i in rk0:
        np.testing.assert_array_equal(rk[i][0], rk0[i][0])
        np.testing.assert_allclose(rk[i][1], rk0[i][1])
    np.testing.assert_array_equal(tk[0], tk0[0])
    # the root keeps its place on the plate
    np.testing.assert_allclose(after.plane.world_to_pixels(tk[1]), px0, atol=1e-4)
    pts = user_points(find_snake(after.stage, "legL"))
    assert pts.keys() == pts0.keys() and all(np.array_equal(pts[f], pts0[f]) for f in pts0)
    assert _md5(shot / "model.usda") == asset
    proc = run_cli("validate", shot, check=True)
    assert "0 errors" in proc.stdout
    info = run_cli("info", shot, check=True).stdout
    assert f"{2 * old_upp:g} units/px" in info and "2 key frames" in info


def test_docstring_examples_run():
    import doctest

    import fauna_usd.proportions as mod

    result = doctest.testmod(mod, extraglobs={"np": np})
    assert result.attempted >= 1 and result.failed == 0
