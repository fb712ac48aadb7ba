"""Occlusion (paper section 3.6): rendered visibility against the analytic ray check.

Real EGL renders through pyrender on this machine (Mesa llvmpipe); the analytic
ray/ellipsoid intersection is the reference. Scene: the built-in human whose
right arm swings across the front of the torso over 20 frames, 160x120 plate.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from fauna_usd import occlusion as occ
from fauna_usd import rotations as rot
from fauna_usd.errors import FaunaError, InputError
from fauna_usd.kinematics import Anatomy, Hierarchy, Model, forward_kinematics, to_world
from fauna_usd.models import builtin_model
from fauna_usd.projection import ImagePlane

PLANE = ImagePlane(160, 120, 0.016)
FRAMES = 20
Y = np.array([0.0, 1.0, 0.0])
Z = np.array([0.0, 0.0, 1.0])
ARM = ("upperArmR", "lowerArmR", "handR")
TORSO = ("pelvis", "abdomen", "chest")


@pytest.fixture(scope="module")
def human():
    return builtin_model("human")


@pytest.fixture(scope="module")
def renderer(human):
    with occ.VisibilityRenderer(human, PLANE) as r:
        yield r


def swing_poses(model):
    """World frames per frame: the right arm swings from the side across the chest."""
    h = model.hierarchy
    _, q = h.rest_pose()
    q = np.repeat(q[None], FRAMES, axis=0)
    theta = np.radians(np.linspace(0.0, 150.0, FRAMES))
    down = rot.from_axis_angle(Z, np.radians(30.0))
    q[:, h.index("upperArmR")] = rot.multiply(rot.from_axis_angle(Y, theta), down)
    q[:, h.index("lowerArmR")] = rot.from_axis_angle(Y, 0.3 * theta)
    return forward_kinematics(h, q, np.tile([0.0, -0.9, 0.0], (FRAMES, 1)))


def anchors(model, rng):
    """Anchors in segment frames: torso (front surface and mid plane), arm, world, off-plate.

    Returns segments (P,), local points (P, 3) (world points for segment -1).
    """
    a, h = model.anatomy, model.hierarchy
    segs, local = [], []
    for name in TORSO + ARM:
        s = h.index(name)
        e = int(np.flatnonzero(a.segments == s)[0])
        n = 60 if name in TORSO else 20
        u = rng.normal(size=(n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        u[:, 2] = np.abs(u[:, 2])  # front hemisphere: on the surface
        if name in TORSO:
            u[n // 2 :, 2] = 0.0  # half of them in the mid plane, inside
            u[n // 2 :, :2] *= rng.uniform(0.0, 0.95, size=(n - n // 2, 1))
        ell = rot.rotate(a.orientations[e], u * a.radii[e]) + a.centers[e]
        segs += [s] * n
        local.append(ell)
    w, hgt = PLANE.world_size
    n = 80
    world = np.column_stack(
        [
            rng.uniform(-w / 2, w / 2, n),
            rng.uniform(-hgt / 2, hgt / 2, n),
            np.where(np.arange(n) % 2 == 0, 3.0, -3.0),
        ]
    )
    segs += [-1] * n
    local.append(world)
    return np.array(segs), np.concatenate(local)


def anchor_world(wr, wp, segs, local):
    out = local.copy()
    m = segs >= 0
    out[m] = to_world(wr, wp, segs[m], local[m])
    return out


def near_edge(ids, pixels):
    """Whether each pixel (x, y) lies within one pixel (8-neighbourhood) of an ID edge."""
    edge = np.zeros(ids.shape, dtype=bool)
    dx = ids[:, 1:] != ids[:, :-1]
    dy = ids[1:, :] != ids[:-1, :]
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:, :] |= dy
    edge[:-1, :] |= dy
    p = np.pad(edge, 1)
    h, w = ids.shape
    near = np.zeros_like(edge)
    for oy in range(3):
        for ox in range(3):
            near |= p[oy : oy + h, ox : ox + w]
    return near[pixels[:, 1], pixels[:, 0]]


def test_arm_in_front_of_torso_rendered_agrees_with_analytic(human, renderer):
    rng = np.random.default_rng(5)
    segs, local = anchors(human, rng)
    wr_all, wp_all = swing_poses(human)
    arm = [human.hierarchy.index(n) for n in ARM]
    torso = np.isin(segs, [human.hierarchy.index(n) for n in TORSO])
    total = agree = 0
    hidden_by_arm = []
    bad_far_from_edge = []
    for f in range(FRAMES):
        wr, wp = wr_all[f], wp_all[f]
        pts = anchor_world(wr, wp, segs, local)
        vis_r = renderer.visibility(wr, wp, segs, pts)
        vis_a = occ.analytic_visibility(human, wr, wp, PLANE, segs, pts)
        ids_a = occ.analytic_segment_image(human, wr, wp, PLANE)
        pixels, inside = occ.anchor_pixels(PLANE, pts)
        front = np.where(inside, ids_a[pixels[:, 1], pixels[:, 0]], -1)
        hidden_by_arm.append(int(np.sum(torso & ~vis_a & np.isin(front, arm))))
        differ = vis_r != vis_a
        total += len(segs)
        agree += int(np.sum(~differ))
        if np.any(differ):
            ok = near_edge(ids_a, pixels[differ]) & inside[differ]
            bad_far_from_edge += [(f, int(i)) for i in np.flatnonzero(differ)[~ok]]
    rate = agree / total
    print(
        f"\nagreement {agree}/{total} = {100 * rate:.2f}%, torso anchors hidden by the arm "
        f"per frame: {hidden_by_arm}"
    )
    assert hidden_by_arm[0] == 0  # arm out to the side: nothing hidden by it
    assert max(hidden_by_arm) >= 20  # arm across the chest: many torso anchors hidden
    assert rate >= 0.99
    assert not bad_far_from_edge, f"disagreements away from a silhouette edge: {bad_far_from_edge}"


def test_rendered_id_and_depth_images_match_ray_intersection(human, renderer):
    wr_all, wp_all = swing_poses(human)
    for f in (0, 10, 19):
        ids_r, z_r = renderer.surface_image(wr_all[f], wp_all[f])
        ids_a, z_a = occ.analytic_surface_image(human, wr_all[f], wp_all[f], PLANE)
        assert ids_r.shape == (PLANE.height, PLANE.width)
        body = np.sum((ids_a >= 0) | (ids_r >= 0))
        yx = np.argwhere(ids_r != ids_a)
        assert len(yx) <= 0.01 * body
        assert np.all(near_edge(ids_a, yx[:, ::-1]))
        # Depth: linear orthographic depth converted to world Z (pyrender's own
        # conversion assumes perspective and would be off by metres here).
        same = (ids_r == ids_a) & (ids_a >= 0)
        dz = np.abs(z_r[same] - z_a[same])
        assert np.median(dz) < 0.05 * PLANE.units_per_pixel
        assert dz.max() < 0.5 * PLANE.units_per_pixel
        assert np.all(np.isneginf(z_r[ids_r < 0]))


def one_ellipsoid_model(radius):
    hier = Hierarchy(names=["body"], parents=[-1], rest_offsets=[[0, 0, 0]], axes=[[0, 1, 0]], lengths=[1.0])
    anatomy = Anatomy(segments=[0], centers=[[0, 0, 0]], radii=[[radius] * 3], orientations=[[0, 0, 0, 1]])
    return Model("dot", hier, anatomy)


def test_camera_is_pixel_exact():
    plane = ImagePlane(64, 48, 0.01)
    model = one_ellipsoid_model(0.3 * plane.units_per_pixel)  # smaller than a pixel
    rng = np.random.default_rng(1)
    pixels = np.vstack(
        [
            [[0, 0], [63, 0], [0, 47], [63, 47], [32, 24]],
            np.column_stack([rng.integers(0, 64, 6), rng.integers(0, 48, 6)]),
        ]
    )
    with occ.VisibilityRenderer(model, plane) as r:
        for x, y in pixels:
            centre = plane.pixels_to_world(np.array([x + 0.5, y + 0.5]), z=0.2)
            wr, wp = forward_kinematics(model.hierarchy, rot.IDENTITY[None], centre)
            ids = r.segment_image(wr, wp)
            assert np.array_equal(np.argwhere(ids == 0), [[y, x]]), (x, y)
            assert np.all(np.floor(plane.world_to_pixels(centre)) == [x, y])
            # The anchor on the world segment behind the dot is hidden; in front it is not.
            vis = r.visibility(
                wr, wp, np.array([-1, -1]), np.array([centre - [0, 0, 1.0], centre + [0, 0, 1.0]])
            )
            assert vis.tolist() == [False, True]


def test_world_anchors_hidden_only_behind_the_creature(human, renderer):
    rng = np.random.default_rng(2)
    wr_all, wp_all = swing_poses(human)
    wr, wp = wr_all[12], wp_all[12]
    w, h = PLANE.world_size
    n = 400
    xy = np.column_stack([rng.uniform(-w / 2, w / 2, n), rng.uniform(-h / 2, h / 2, n)])
    segs = np.full(n, -1)
    ids_a = occ.analytic_segment_image(human, wr, wp, PLANE)
    for zval, method in [(2.0, "front"), (-2.0, "behind")]:
        pts = np.column_stack([xy, np.full(n, zval)])
        vis_r = renderer.visibility(wr, wp, segs, pts)
        vis_a = occ.analytic_visibility(human, wr, wp, PLANE, segs, pts)
        if method == "front":
            assert vis_r.all() and vis_a.all()
        else:
            pixels, _ = occ.anchor_pixels(PLANE, pts)
            on_body = ids_a[pixels[:, 1], pixels[:, 0]] >= 0
            assert 20 < on_body.sum() < n - 20
            assert np.array_equal(vis_a, ~on_body)
            differ = vis_r != vis_a
            assert np.all(near_edge(ids_a, pixels[differ]))


def test_anchors_off_the_plate_are_visible(human, renderer):
    wr, wp = swing_poses(human)
    w, h = PLANE.world_size
    pts = np.array(
        [[w, 0.0, -5.0], [0.0, h, -5.0], [-w / 2 - 1e-3, 0.0, -5.0], [w / 2, 0.0, -5.0]]
    )  # x = w/2 is the right border
    segs = np.array([-1, 0, 3, -1])
    assert renderer.visibility(wr[10], wp[10], segs, pts).all()
    assert occ.analytic_visibility(human, wr[10], wp[10], PLANE, segs, pts).all()
    assert renderer.visibility(wr[10], wp[10], np.zeros(0, int), np.zeros((0, 3))).shape == (0,)


def test_own_segment_never_hides_its_anchor(human, renderer):
    """An anchor behind its own segment's surface (e.g. at the segment centre) is visible."""
    wr_all, wp_all = swing_poses(human)
    wr, wp = wr_all[0], wp_all[0]
    a = human.anatomy
    segs = a.segments.copy()
    centres = to_world(wr, wp, segs, a.centers)
    ids = occ.analytic_segment_image(human, wr, wp, PLANE)
    pixels, _ = occ.anchor_pixels(PLANE, centres)
    own_front = ids[pixels[:, 1], pixels[:, 0]] == segs
    assert own_front.sum() >= 10
    assert renderer.visibility(wr, wp, segs, centres)[own_front].all()
    assert occ.analytic_visibility(human, wr, wp, PLANE, segs, centres)[own_front].all()


def test_factory_falls_back_with_one_warning_line(human, monkeypatch):
    class NoGL:
        def __init__(self, *args, **kwargs):
            raise RuntimeError("eglInitialize failed:\nno display")

    monkeypatch.setattr(occ, "VisibilityRenderer", NoGL)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        vis = occ.make_visibility(human, PLANE)
    msgs = [str(w.message) for w in caught if issubclass(w.category, occ.OcclusionFallbackWarning)]
    assert len(msgs) == 1 and "\n" not in msgs[0]
    assert "no display" in msgs[0] and "PYOPENGL_PLATFORM=egl" in msgs[0]
    assert occ.EGL_PACKAGES in msgs[0]
    assert vis.method == "analytic"
    wr, wp = swing_poses(human)
    segs, local = anchors(human, np.random.default_rng(3))
    pts = anchor_world(wr[15], wp[15], segs, local)
    expected = occ.analytic_visibility(human, wr[15], wp[15], PLANE, segs, pts)
    with vis:
        assert np.array_equal(vis.visibility(wr[15], wp[15], segs, pts), expected)
        assert not expected.all()
    with pytest.raises(FaunaError, match="closed"):
        vis.visibility(wr[15], wp[15], segs, pts)


def test_factory_falls_back_when_platform_is_not_egl(tmp_path):
    """A real failure in a fresh interpreter: PYOPENGL_PLATFORM names another platform."""
    code = (
        "import warnings; warnings.simplefilter('always')\n"
        "from fauna_usd.models import builtin_model\n"
        "from fauna_usd.projection import ImagePlane\n"
        "from fauna_usd.occlusion import make_visibility\n"
        "v = make_visibility(builtin_model('human'), ImagePlane(32, 24, 0.1))\n"
        "print('METHOD', v.method)\n"
    )
    env = dict(os.environ, PYOPENGL_PLATFORM="osmesa", PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "METHOD analytic" in out.stdout
    lines = [ln for ln in out.stderr.splitlines() if "OcclusionFallbackWarning" in ln]
    assert len(lines) == 1 and "'osmesa'" in lines[0] and "libegl1" in lines[0]


def test_factory_choices_and_input_errors(human, renderer):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert occ.make_visibility(human, PLANE, prefer="analytic").method == "analytic"
    with pytest.raises(InputError, match="egl, analytic"):
        occ.make_visibility(human, PLANE, prefer="osmesa")
    with pytest.raises(InputError, match="subdivisions"):
        occ.VisibilityRenderer(human, PLANE, subdivisions=9)
    wr, wp = swing_poses(human)
    with pytest.raises(InputError, match="19 segments"):
        renderer.visibility(wr[0][:5], wp[0], np.array([0]), np.zeros((1, 3)))
    with pytest.raises(InputError, match="out of range"):
        renderer.visibility(wr[0], wp[0], np.array([19]), np.zeros((1, 3)))
    with pytest.raises(InputError, match=r"\(P, 3\)"):
        occ.analytic_visibility(human, wr[0], wp[0], PLANE, np.array([0, 1]), np.zeros((2, 2)))
    with pytest.raises(InputError, match="integer"):
        occ.analytic_visibility(human, wr[0], wp[0], PLANE, np.array([0.5]), np.zeros((1, 3)))


def test_one_scene_per_track(human, renderer):
    """Frames change only node poses: the same nodes and meshes stay in the scene.

    Closing one renderer leaves the others working (pyrender's own delete
    terminates the EGL display they share)."""
    wr, wp = swing_poses(human)
    r = occ.VisibilityRenderer(human, PLANE)
    nodes = set(r._scene.nodes)
    first = r.segment_image(wr[3], wp[3])
    for f in range(FRAMES):
        r.segment_image(wr[f], wp[f])
    assert set(r._scene.nodes) == nodes
    assert np.array_equal(r.segment_image(wr[3], wp[3]), first)
    r.close()
    r.close()
    with pytest.raises(FaunaError, match="closed"):
        r.segment_image(wr[3], wp[3])
    assert np.array_equal(renderer.segment_image(wr[3], wp[3]), first)


def test_scissored_render_equals_the_full_render(human, renderer):
    """Visibility renders only the anchors' rectangle (a GL scissor box): the
    result equals the hidden-anchor rule on the whole plate's render, and a full
    render after it is whole again."""
    from fauna_usd.occlusion.rule import anchor_pixels, hidden_mask

    wr_all, wp_all = swing_poses(human)
    seg, local = anchors(human, np.random.default_rng(5))
    arm = np.isin(seg, [human.hierarchy.index(n) for n in ARM])  # a box of part of the plate
    seg, local = seg[arm], local[arm]
    for f in (0, 10, 19):
        wr, wp = wr_all[f], wp_all[f]
        aw = anchor_world(wr, wp, seg, local)
        got = renderer.visibility(wr, wp, seg, aw)
        ids, z = renderer.surface_image(wr, wp)
        px, inside = anchor_pixels(PLANE, aw)
        want = np.ones(len(seg), bool)
        p = px[inside]
        want[inside] = ~hidden_mask(ids[p[:, 1], p[:, 0]], z[p[:, 1], p[:, 0]], seg[inside], aw[inside, 2])
        np.testing.assert_array_equal(got, want)
        assert np.count_nonzero(ids >= 0) > 0.05 * ids.size  # the whole body again, not the last box
