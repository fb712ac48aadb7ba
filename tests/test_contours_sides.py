"""Side appearance (issue 14 item 2): a snake learns the colour of its two
sides and snaps to the subject's edge, not to a background edge a few pixels
away. Generated images with analytic truth; pixels x right, y down."""

import numpy as np
import pytest

from fauna_usd.contours import Reference, SnakeParams, snap_frame
from fauna_usd.contours import forces as F
from fauna_usd.contours.params import SideModel, polyline_normals
from fauna_usd.contours.snap import pack, packed_normals, refine_across, side_weights, snap_to_edges
from fauna_usd.errors import InputError
from fauna_usd.prep import PrepSettings, prepare

H, W = 80, 120
SUBJECT = (0.8, 0.5, 0.35)  # a warm subject, luma ~0.57
NEAR_BG, FAR_BG = 0.45, 0.08  # grey background with a strong dark stripe edge
PREP = PrepSettings(blur_sigma=1.5)
YS = np.linspace(15, 65, 8)


def scene(x_edge=50.0, x_bg=55.0, subject=SUBJECT, noise=0.0, seed=0):
    """RGB: the subject left of ``x_edge``, background right of it with a
    stronger edge at ``x_bg`` (parallel, a few pixels away)."""
    col = np.arange(W, dtype=float)[None, :, None]
    inside = np.clip(x_edge - col, 0, 1)  # pixel coverage: anti-aliased, exact edges
    near = np.clip(x_bg - col, 0, 1)
    bg = FAR_BG + (NEAR_BG - FAR_BG) * near
    img = inside * np.asarray(subject, float) + (1 - inside) * bg
    img = np.broadcast_to(img, (H, W, 3)).astype(np.float32)
    if noise:
        img = img + np.random.default_rng(seed).normal(0, noise, img.shape).astype(np.float32)
    return np.clip(img, 0, 1)


def on_edge(x):
    return np.stack([np.full_like(YS, x), YS], axis=1)


def snap(points, prep, params, ref):
    out = snap_frame([points], prep, [params], [ref])
    return refine_across(
        out, prep.energy, weights=lambda pl, off: side_weights(pl, prep, [params], [ref], off)
    )[0]


def test_the_learned_sides_are_the_subject_and_the_background():
    prep = prepare(scene(), PREP)
    pts = on_edge(50.0)  # walking down: +normal points to -x (the subject)
    sides = SideModel.learn(prep, pts, width=4)
    assert np.allclose(polyline_normals(pts), [-1, 0])
    subject = F.colour_features(prep, np.array([40]), np.array([20]))[0]
    np.testing.assert_allclose(sides.means[:, 0], np.tile(subject, (len(pts), 1)), atol=1e-6)
    assert np.allclose(sides.means[:, 1, 0], NEAR_BG, atol=0.01)
    assert np.all(sides.spreads < 1e-6)
    # explicit choices; "right" is along the normals
    assert SideModel.learn(prep, pts, inside="right").inside == 0
    assert SideModel.learn(prep, pts, inside="left").inside == 1
    assert SideModel.learn(prep, pts, inside=-1).inside == 1


def test_auto_inside_is_the_uniform_side_or_toward_the_centroid():
    img = scene(x_bg=200)
    rng = np.random.default_rng(3)
    img[:, 50:] = rng.uniform(0.1, 0.9, (H, W - 50, 3))  # cluttered background
    prep = prepare(img.astype(np.float32), PREP)
    assert SideModel.learn(prep, on_edge(50.0)).inside == 0  # the subject, +normal
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    circle = np.stack([60 + 20 * np.cos(t), 40 + 20 * np.sin(t)], 1)  # clockwise on screen
    toward = np.einsum("ij,ij->i", polyline_normals(circle), circle.mean(0) - circle).sum()
    assert SideModel.learn(prep, circle).inside == (0 if toward > 0 else 1)


def test_weight_zero_is_the_papers_intensity_force_exactly():
    prep = prepare(scene(noise=0.05), PREP)
    pts = on_edge(52.3)
    plain = snap_frame([pts], prep, [SnakeParams()], [Reference.from_points(pts, prep)])[0]
    learned = Reference.from_points(on_edge(50.0), prep, params=SnakeParams(side=1.0))
    off = snap_frame([pts], prep, [SnakeParams(side=0.0)], [learned])[0]
    np.testing.assert_array_equal(plain, off)
    m = F.side_match(
        prep,
        pts[:, None, :] + [[[0, 0]]],
        polyline_normals(pts),
        learned.sides.means,
        learned.sides.spreads,
        np.zeros(len(pts), int),
        width=4,
        sigma=0.08,
    )
    e0 = F.side_intensity_force(
        prep,
        pts,
        polyline_normals(pts),
        learned.sides.means,
        learned.sides.spreads,
        np.zeros(len(pts), int),
        weight=0.0,
        width=4,
        sigma=0.08,
    )
    _, g = F.bilinear_gradient(prep.energy, pts)
    np.testing.assert_allclose(e0, g, atol=1e-12)
    assert m.shape == (len(pts), 1) and np.all((0 <= m) & (m <= 1))


@pytest.mark.parametrize("start", [2.0, 2.5, 3.0])
def test_a_background_edge_a_few_pixels_away_does_not_take_the_snake(start):
    """Subject edge at x = 50 (weak, contrast 0.12), background edge at 55
    (strong, 0.37). Learned on the true edge, started ``start`` px toward the
    background: the paper's weights jump to the background edge, the side term
    keeps the snake on the subject's edge."""
    prep = prepare(scene(noise=0.01), PREP)
    truth = on_edge(50.0)
    old = SnakeParams(side=0.0)  # the paper's weights
    new = SnakeParams(side=1.0)
    jumped = snap(truth + [start, 0], prep, old, Reference.from_points(truth, prep, params=old))
    assert np.all(np.abs(jumped[:, 0] - 55.0) < 1.0)  # today's snap: on the background
    kept = snap(truth + [start, 0], prep, new, Reference.from_points(truth, prep, params=new))
    assert np.all(np.abs(kept[:, 0] - 50.0) < 1.0)


def test_a_slowly_changing_subject_still_matches_its_learned_sides():
    """The subject walks 0.375 px a frame toward a fixed background edge (9 px
    to 5 px away) while its colour drifts (warm to pale, luma +0.13 over 24
    frames); learned at frame 0 only, each frame starts from the last one's
    points carried 1.5 px too far."""
    n = 24
    new = SnakeParams(side=1.0)
    x0 = 42.0
    prep0 = prepare(scene(x_edge=x0, x_bg=56.0), PREP)
    ref = Reference.from_points(on_edge(x0), prep0, params=new)
    pts = on_edge(x0)
    worst = 0.0
    for f in range(1, n + 1):
        s = f / n
        colour = tuple(np.array(SUBJECT) * (1 - s) + np.array([0.85, 0.65, 0.55]) * s)
        x = x0 + 0.375 * f
        prep = prepare(scene(x_edge=x, x_bg=56.0, subject=colour, noise=0.01, seed=f), PREP)
        pts = snap(pts + [1.5, 0], prep, new, ref)  # carried a little too far each frame
        worst = max(worst, float(np.abs(pts[:, 0] - x).max()))
    assert worst < 1.0
    truth = on_edge(x)
    factor = side_weights([truth], prep, [new], [ref], [0.0])[0]
    assert np.all(factor > 0.5)  # the drifted subject still matches what was learned


def test_snap_to_edges_learns_where_it_starts():
    prep = prepare(scene(noise=0.01), PREP)
    rough = on_edge(50.8)
    out = snap_to_edges(rough, prep, SnakeParams(side=1.0), inside="right")
    assert np.all(np.abs(out[:, 0] - 50.0) < 1.0)


def test_packed_normals_are_each_snakes_polyline_normals():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(0, 50, (5, 2)), rng.uniform(0, 50, (3, 2))
    got = packed_normals(np.concatenate([a, b]), pack([5, 3]))
    np.testing.assert_allclose(got, np.concatenate([polyline_normals(a), polyline_normals(b)]))


@pytest.mark.parametrize(
    "bad",
    [dict(side=1.5), dict(side=-0.1), dict(side_width=0.5), dict(side_sigma=0.0), dict(inside_side="inner")],
)
def test_bad_side_parameters_are_refused(bad):
    with pytest.raises(InputError, match="fauna:"):
        SnakeParams(**bad)


def test_the_side_parameters_are_read_from_the_stage(tmp_path):
    import contours_shot

    from fauna_usd.cli import snake as cli
    from fauna_usd.stage import snakes as S

    d = contours_shot.build_shot(tmp_path / "shot", n_frames=3, first=1)
    assert cli.main(["add", str(d), "--name", "edge", "--frame", "1", "--points", "40,30 44,40 48,50"]) == 0
    shot = contours_shot.open_shot(d)
    prim = S.find_snake(shot.stage, "edge")
    p, d0 = S.snake_params(prim), SnakeParams()  # schema fallbacks = the defaults
    assert (p.side, p.side_width, p.inside_side) == (d0.side, d0.side_width, d0.inside_side)
    assert p.side_sigma == pytest.approx(d0.side_sigma)
    prim.GetAttribute("fauna:weight:side").Set(0.7)
    prim.GetAttribute("fauna:sideWidth").Set(6.0)
    prim.GetAttribute("fauna:sideSigma").Set(0.12)
    prim.GetAttribute("fauna:insideSide").Set("left")
    p = S.snake_params(prim)
    assert (p.side, p.side_width, p.inside_side) == (pytest.approx(0.7), 6.0, "left")
    assert p.side_sigma == pytest.approx(0.12)
    prim.GetAttribute("fauna:weight:side").Set(2.0)
    with pytest.raises(InputError, match="edge.*fauna:weight:side"):
        S.snake_params(prim)


# -- snake auto on image edges (issue 14 item 5) ------------------------------------------


def figure_offset_from_model(plane, half_width=0.2, blob=True, seed=0):
    """The image of the two-limb model's limb drawn twice as wide as the model
    (image outline ~10 px outside the model's), on a textured background; with
    ``blob``, a body-coloured block joins the limb's +x side for world y 0.1..0.3
    and reaches beyond any band, so no edge is there."""
    s = 4
    w, h = plane.width, plane.height
    cols, rows = np.meshgrid((np.arange(w * s) + 0.5) / s, (np.arange(h * s) + 0.5) / s)
    xy = plane.pixels_to_world(np.stack([cols, rows], -1))[..., :2]
    body = (xy[..., 0] / half_width) ** 2 + (xy[..., 1] / 0.5) ** 2 <= 1.0
    if blob:
        body |= (xy[..., 0] >= 0) & (xy[..., 0] <= 0.9) & (xy[..., 1] >= 0.1) & (xy[..., 1] <= 0.3)
    cov = body.reshape(h, s, w, s).mean(axis=(1, 3))[..., None]
    rng = np.random.default_rng(seed)
    bg = 0.55 + 0.05 * rng.standard_normal((h, w, 1))
    img = cov * np.array([0.2, 0.3, 0.7]) + (1 - cov) * (bg * np.array([1.2, 1.0, 0.7]))
    return np.clip(img, 0, 1).astype(np.float32)


def test_snake_auto_moves_points_from_the_models_outline_onto_the_image_edge():
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from test_autosnakes import PLANE, pose, two_limbs

    from fauna_usd.autosnakes import EdgeSearch, _on_image_edges, plan_snakes
    from fauna_usd.occlusion import analytic_segment_image

    model = two_limbs(front_z=-0.3)
    wr, wp = pose(model)
    seg = analytic_segment_image(model, wr, wp, PLANE)
    plans = plan_snakes(model, wr, wp, PLANE, seg, segments=["limb"], spacing=5.0)
    ((plan0, on_model),) = plans
    assert plan0.side == 1  # the +x side
    prep = prepare(figure_offset_from_model(PLANE), PrepSettings(blur_sigma=1.0))
    world0 = PLANE.pixels_to_world(on_model)
    ((plan, pts),) = _on_image_edges(EdgeSearch(prep, band=20.0), model, wr, wp, PLANE, plans, 3)
    world = PLANE.pixels_to_world(pts)
    # the model's outline is ~10 px inside the image's
    t = np.linspace(0, 2 * np.pi, 20000)
    ellipse = np.stack([0.2 * np.cos(t), 0.5 * np.sin(t)], 1)
    dist_px = lambda w: np.min(np.linalg.norm(w[:, None, :2] - ellipse[None], axis=2), 1) / 0.01
    blob_rows = (world0[:, 1] > 0.08) & (world0[:, 1] < 0.32)
    assert np.median(dist_px(world0[~blob_rows])) > 7.0
    # found points end on the image edge within 1 px ...
    assert np.all(dist_px(world) < 1.0), dist_px(world)
    print(
        f"model outline {np.median(dist_px(world0[~blob_rows])):.1f} px off the image's; "
        f"{len(pts)}/{len(on_model)} points kept, worst {dist_px(world).max():.2f} px"
    )
    # ... and those level with the block (no edge within the band) are left out
    kept_y = world[:, 1]
    assert not np.any((kept_y > 0.12) & (kept_y < 0.28))
    assert len(pts) >= 0.6 * (~blob_rows).sum()
    # and the kept fractions are the kept points' places on the segment
    assert len(plan.fractions) == len(pts) and set(plan.fractions) <= set(plan0.fractions)


def test_snake_auto_verb_writes_the_models_inside_side_and_the_side_weight(tmp_path):
    from conftest import run_cli
    from mocap_data import data_file

    from fauna_usd.mocap import load_motion
    from fauna_usd.stage import snakes as S
    from fauna_usd.stage.shot import Shot
    from fauna_usd.synth import synth

    out = tmp_path / "s"
    synth(
        load_motion(data_file("cmu/01_01.bvh")),
        out,
        start=1,
        count=3,
        size=(160, 120),
        keys_every=2,
        snakes="none",
    )
    proc = run_cli(
        "snake-auto",
        out,
        "--frame",
        2,
        "--segments",
        "LeftUpLeg,RightLeg",
        "--band",
        "8",
        "--side-weight",
        "0.6",
    )
    assert proc.returncode == 0, proc.stderr
    shot = Shot.open(out)
    for prim in shot.snake_prims():
        p = S.snake_params(prim)
        assert p.side == pytest.approx(0.6) and p.inside_side in ("left", "right")
    # placed again on the model's outline: the new point count replaces the snake
    proc = run_cli("snake-auto", out, "--frame", 2, "--segments", "LeftUpLeg,RightLeg", "--on-model")
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("snake-auto", out, "--frame", 2, "--band", "-3")
    assert proc.returncode == 1 and "--band" in proc.stderr


def test_inside_toward_the_anchor_segments_axis():
    from fauna_usd.contours.params import inside_toward

    pts = on_edge(50.0)  # walking down: the normals point to -x
    axis_left = np.tile([[40.0, 10.0]], (len(pts), 1)), np.tile([[40.0, 70.0]], (len(pts), 1))
    assert inside_toward(pts, *axis_left) == 1
    axis_right = (axis_left[0] + [20, 0], axis_left[1] + [20, 0])
    assert inside_toward(pts, *axis_right) == -1
    assert inside_toward(pts[::-1], *axis_right) == 1  # reversing the points flips the normals


def test_the_flat_gathers_read_the_numbers_of_two_dimensional_indexing():
    """The forces gather pixels by flat index (``take``, faster): bit for bit the values
    of ``image[rows, cols]`` and of the channels computed from them."""
    rng = np.random.default_rng(5)
    prep = prepare(rng.random((37, 53, 3)).astype(np.float32), PREP)
    xy = rng.uniform(-3, 58, (200, 2))
    r0, c0, fx, fy = F._cells(prep.energy.shape, xy)
    e = prep.energy
    want = F._bilinear(e[r0, c0], e[r0, c0 + 1], e[r0 + 1, c0], e[r0 + 1, c0 + 1], fx, fy)
    got = F.bilinear_gradient(e, xy)
    for a, b in zip(got, want):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    rows, cols = rng.integers(0, 37, (6, 40)), rng.integers(0, 53, (6, 40))
    g = prep.grey[rows, cols].astype(float) / 255.0
    s = 0.5 * prep.saturation[rows, cols].astype(float)
    h = np.radians(prep.hue[rows, cols].astype(float))
    want = np.stack([g, s * np.cos(h), s * np.sin(h)])
    assert F._colour_channels(prep, rows * 53 + cols).tobytes() == want.tobytes()


def test_a_large_side_match_computes_each_pixel_once_with_the_same_numbers(monkeypatch):
    """Above ``_DEDUP_MIN`` samples the channels of the distinct pixels are computed once and
    gathered back: the match is bit for bit the one computing every sample."""
    rng = np.random.default_rng(7)
    prep = prepare(rng.random((60, 90, 3)).astype(np.float32), PREP)
    pts = rng.uniform(0, 90, (300, 2)) * [1, 60 / 90]
    nrm = polyline_normals(pts)
    pos = pts[:, None, :] + np.arange(-6, 6.5, 0.5)[None, :, None] * nrm[:, None, :]  # a search band
    means, spreads = rng.random((300, 2, 3)), rng.random((300, 2)) * 0.1
    inside = rng.integers(0, 2, 300)
    args = (prep, pos, nrm, means, spreads, inside)
    assert pos.shape[0] * pos.shape[1] * 8 >= F._DEDUP_MIN  # the deduplicated path runs
    fast = F.side_match(*args, width=4, sigma=0.08)
    monkeypatch.setattr(F, "_DEDUP_MIN", 10**12)
    every = F.side_match(*args, width=4, sigma=0.08)
    assert fast.tobytes() == every.tobytes()
