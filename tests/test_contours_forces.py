"""Each force of paper section 3.2 alone does what the paper says."""

import numpy as np
import pytest

from fauna_usd.contours import Reference, SnakeParams, snap_frame, turning_angles
from fauna_usd.contours import forces as F
from fauna_usd.contours.params import edge_lengths
from fauna_usd.contours.snap import pack
from fauna_usd.errors import InputError
from fauna_usd.prep import PrepSettings, prepare

ONLY = dict(intensity=0.0, hue=0.0, gravity=0.0, length=0.0, angle=0.0, keep_spacing=False)


def flat_prepared(h=60, w=80, value=0.5):
    return prepare(np.full((h, w, 3), value, np.float32), PrepSettings(blur_sigma=0))


def line_prepared(x=40.0, h=60, w=80, sigma=2.0):
    """Energy is a vertical ridge at x (the edge the intensity force climbs)."""
    img = np.full((h, w, 3), 0.2, np.float32)
    img[:, int(x) :] = 0.8
    return prepare(img, PrepSettings(blur_sigma=sigma))


def test_bilinear_matches_the_paper_formula_and_its_gradient():
    rng = np.random.default_rng(1)
    img = rng.random((10, 12))
    xy = rng.uniform(1.0, 9.0, size=(50, 2))
    val, grad = F.bilinear_gradient(img, xy)
    u, v = xy[:, 0] - 0.5, xy[:, 1] - 0.5
    c, r = np.floor(u).astype(int), np.floor(v).astype(int)
    x, y = u - c, v - r
    e00, e10, e01, e11 = img[r, c], img[r, c + 1], img[r + 1, c], img[r + 1, c + 1]
    expect = (1 - y) * ((1 - x) * e00 + x * e10) + y * ((1 - x) * e01 + x * e11)
    np.testing.assert_allclose(val, expect, atol=1e-12)
    h = 1e-6  # finite differences inside the cell
    inside = (x > 1e-3) & (x < 1 - 1e-3) & (y > 1e-3) & (y < 1 - 1e-3)
    vx, _ = F.bilinear_gradient(img, xy + [h, 0])
    vy, _ = F.bilinear_gradient(img, xy + [0, h])
    np.testing.assert_allclose(((vx - val) / h)[inside], grad[inside, 0], atol=1e-5)
    np.testing.assert_allclose(((vy - val) / h)[inside], grad[inside, 1], atol=1e-5)


def test_intensity_force_drives_points_onto_the_edge():
    prep = line_prepared(x=40.0)
    pts = np.array([[36.0, 20.0], [44.5, 40.0]])
    params = SnakeParams(**{**ONLY, "intensity": 1.0})
    out = snap_frame([pts], prep, [params], [Reference.from_points(pts)], max_iterations=60)[0]
    np.testing.assert_allclose(out[:, 0], 40.0, atol=0.6)
    np.testing.assert_allclose(out[:, 1], pts[:, 1], atol=0.5)  # along the edge: no push


def test_intensity_accumulated_along_edges_reaches_points_off_the_edge():
    """Both end points sit on flat ground; only the middle of their edge crosses
    the ridge: point-only forces vanish, edge-sampled forces pull toward it."""
    img = np.full((60, 80, 3), 0.2, np.float32)
    img[28:32, :] = 0.9  # a horizontal bright band around y = 30
    prep = prepare(img, PrepSettings(edges="none", blur_sigma=2.0))
    pts = np.array([[10.0, 12.0], [70.0, 48.0]])  # the edge crosses y = 30 at x = 40
    edges = pack([2]).edges
    at_points = F.intensity_force(prep.energy, pts, edges)
    along = F.intensity_force(prep.energy, pts, edges, samples_per_edge=15)
    assert np.abs(at_points).max() < 1e-3
    assert along[0, 1] > 1e-3 and along[1, 1] < -1e-3  # toward y = 30 from each side


def test_hue_force_pulls_toward_the_initial_hue():
    w, h = 90, 20
    hsv = np.zeros((h, w, 3), np.float32)
    hsv[..., 0] = np.linspace(0, 300, w)[None, :]  # hue ramp along x, degrees
    hsv[..., 1] = 1.0
    hsv[..., 2] = 0.8
    import cv2

    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    prep = prepare(rgb, PrepSettings(blur_sigma=0))
    x_target = 30.5  # pixel column 30: hue 300 * 30 / 89
    target_hue = prep.hue[10, 30]
    pts = np.array([[50.5, 8.0], [12.5, 12.0]])
    ref = Reference(lengths=edge_lengths(pts), angles=np.zeros(0), hues=np.array([target_hue, target_hue]))
    # a gentle ramp (3.4 degrees a pixel) gives a small force: a large weight
    params = SnakeParams(**{**ONLY, "hue": 40.0})
    out = snap_frame([pts], prep, [params], [ref], max_iterations=60)[0]
    np.testing.assert_allclose(out[:, 0], x_target, atol=1.0)


def test_hue_difference_is_circular():
    assert F.circular_difference(350.0, 10.0) == pytest.approx(20.0)
    assert F.circular_difference(10.0, 190.0) == pytest.approx(180.0)
    # across the 0/360 wrap the force still points to the nearest similar hue
    hue = np.zeros((4, 4), np.float32)
    hue[:, 2:] = 20.0
    hue[:, :2] = 340.0
    f = F.hue_force(hue, np.array([[2.0, 2.0]]), np.array([350.0 + 5]))  # 355: nearer 340
    assert f[0, 0] < 0


def test_gravity_moves_one_pixel_per_iteration_along_its_direction():
    prep = flat_prepared()
    pts = np.array([[20.0, 20.0], [30.0, 20.0], [40.0, 25.0]])
    params = SnakeParams(**{**ONLY, "gravity": 5.0, "gravity_direction": (3.0, 4.0)})
    out, it = snap_frame(
        [pts], prep, [params], [Reference.from_points(pts)], max_iterations=7, return_iterations=True
    )
    np.testing.assert_allclose(out[0] - pts, np.tile([0.6 * 7, 0.8 * 7], (3, 1)), atol=1e-9)
    assert it[0] == 7


def test_points_stay_on_the_plate():
    prep = flat_prepared(h=30, w=40)
    pts = np.array([[20.0, 25.0], [25.0, 28.0]])
    params = SnakeParams(**{**ONLY, "gravity": 1.0})
    out = snap_frame([pts], prep, [params], [Reference.from_points(pts)], max_iterations=20)[0]
    np.testing.assert_allclose(out[:, 1], 30.0)


def test_angle_force_is_the_papers_formula():
    p = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])  # turn +90 degrees
    tri = pack([3]).triplets
    f = F.angle_force(p, tri, np.array([0.0]))  # reference: straight
    alpha = -np.pi / 2
    a, b = p[1] - p[0], p[2] - p[1]
    np.testing.assert_allclose(f[0], 0.25 * alpha * np.array([-a[1], a[0]]))
    np.testing.assert_allclose(f[2], 0.25 * alpha * np.array([-b[1], b[0]]))
    np.testing.assert_allclose(f[1], -f[0] - f[2])
    np.testing.assert_allclose(f.sum(axis=0), 0, atol=1e-12)


def test_angle_force_restores_a_bent_snake():
    ref_pts = np.array([[10.0, 30.0], [20, 30], [30, 32], [40, 30], [50, 30]])
    ref = Reference.from_points(ref_pts)
    bent = ref_pts.copy()
    bent[2] = [30.0, 40.0]
    params = SnakeParams(**{**ONLY, "angle": 0.5})
    before = np.abs(turning_angles(bent) - ref.angles).max()
    out = snap_frame([bent], flat_prepared(), [params], [ref], max_iterations=200)[0]
    after = np.abs(turning_angles(out) - ref.angles).max()
    assert before > 0.5 and after < 0.02


def test_length_force_restores_absolute_lengths():
    ref_pts = np.array([[10.0, 30.0], [20, 30], [30, 30], [40, 30]])
    ref = Reference.from_points(ref_pts)
    stretched = ref_pts * [1.4, 1.0] + [0, 0]
    params = SnakeParams(**{**ONLY, "length": 0.3})
    out = snap_frame([stretched], flat_prepared(), [params], [ref], max_iterations=200, tolerance=1e-4)[0]
    np.testing.assert_allclose(edge_lengths(out), ref.lengths, atol=0.02)
    # equal and opposite: the centroid does not move
    np.testing.assert_allclose(out.mean(axis=0), stretched.mean(axis=0), atol=1e-9)


def test_relative_length_keeps_ratios_not_sizes():
    ref_pts = np.array([[10.0, 30.0], [20, 30], [40, 30], [50, 30]])  # lengths 10, 20, 10
    ref = Reference.from_points(ref_pts)
    e = pack([4])
    scaled = (ref_pts - 30) * 1.5 + 30
    f = F.length_force(
        scaled, e.edges, ref.lengths, mode="relative", prev_edge=e.prev_edge, next_edge=e.next_edge
    )
    np.testing.assert_allclose(f, 0, atol=1e-12)  # uniform scale keeps every ratio
    bad = scaled.copy()
    bad[2, 0] += 6.0  # middle edge too long for its neighbours
    params = SnakeParams(**{**ONLY, "length": 0.2, "length_mode": "relative"})
    out = snap_frame([bad], flat_prepared(), [params], [ref], max_iterations=300)[0]
    L = edge_lengths(out)
    assert L[1] / L[0] == pytest.approx(2.0, abs=0.05)
    assert L[1] / L[2] == pytest.approx(2.0, abs=0.05)


def test_occluded_points_get_no_external_force_but_keep_internal_ones():
    prep = flat_prepared()
    pts = np.array([[20.0, 20.0], [30.0, 20.0], [40.0, 20.0]])
    ref = Reference.from_points(pts)
    vis = np.array([True, False, True])
    grav = SnakeParams(**{**ONLY, "gravity": 1.0})
    out = snap_frame([pts], prep, [grav], [ref], [vis], max_iterations=3)[0]
    np.testing.assert_allclose(out[1], pts[1])  # hidden: gravity does not act
    np.testing.assert_allclose(out[[0, 2], 1], 23.0)
    both = SnakeParams(**{**ONLY, "gravity": 1.0, "angle": 0.5})
    out = snap_frame([pts], prep, [both], [ref], [vis], max_iterations=3)[0]
    assert out[1, 1] > 20.5  # pulled along by its neighbours through the angle force


def test_coincident_points_give_no_nan():
    prep = line_prepared()
    pts = np.array([[30.0, 20.0], [30.0, 20.0], [30.0, 20.0], [35.0, 25.0]])
    ref = Reference.from_points(pts)
    assert np.all(np.isfinite(ref.angles))
    params = SnakeParams(length=1.0, angle=1.0, length_mode="relative")
    out = snap_frame([pts], prep, [params], [ref], max_iterations=20)[0]
    assert np.all(np.isfinite(out))
    ref2 = Reference.from_points(np.array([[30.0, 20], [35, 20], [40, 20], [45, 20]]))
    out = snap_frame([pts], prep, [SnakeParams(length=1.0, angle=1.0)], [ref2], max_iterations=20)[0]
    assert np.all(np.isfinite(out))


def test_each_point_moves_at_most_one_pixel_per_iteration_and_is_deterministic():
    rng = np.random.default_rng(5)
    img = rng.random((60, 80, 3)).astype(np.float32)
    prep = prepare(img, PrepSettings(blur_sigma=1.0))
    pts = [rng.uniform(10, 50, (6, 2)), rng.uniform(10, 50, (4, 2))]
    refs = [Reference.from_points(p * 0.5 + 5, prep) for p in pts]
    params = [
        SnakeParams(intensity=50, length=5, angle=5, hue=3, keep_spacing=False),
        SnakeParams(gravity=9, length_mode="relative", keep_spacing=False),
    ]
    one = snap_frame(pts, prep, params, refs, max_iterations=1)
    for a, b in zip(pts, one):
        assert np.linalg.norm(b - a, axis=1).max() <= 1.0 + 1e-12
    a = snap_frame(pts, prep, params, refs)
    b = snap_frame(pts, prep, params, refs)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_snakes_are_independent_when_concatenated():
    prep = line_prepared()
    p1 = np.array([[36.0, 10.0], [37.0, 20.0], [36.0, 30.0]])
    p2 = np.array([[44.0, 40.0], [45.0, 50.0]])
    r1, r2 = Reference.from_points(p1), Reference.from_points(p2)
    s1, s2 = SnakeParams(), SnakeParams(intensity=0.5, length_mode="relative")
    both = snap_frame([p1, p2], prep, [s1, s2], [r1, r2], max_iterations=25)
    np.testing.assert_allclose(both[0], snap_frame([p1], prep, [s1], [r1], max_iterations=25)[0])
    np.testing.assert_allclose(both[1], snap_frame([p2], prep, [s2], [r2], max_iterations=25)[0])


def test_bad_inputs_raise_clear_errors():
    prep = flat_prepared()
    p = np.array([[1.0, 2.0], [3.0, 4.0]])
    ref = Reference.from_points(p)
    with pytest.raises(InputError, match="at least 2"):
        snap_frame([p[:1]], prep, [SnakeParams()], [ref])
    with pytest.raises(InputError, match="NaN"):
        snap_frame([np.array([[1.0, np.nan], [2, 2]])], prep, [SnakeParams()], [ref])
    with pytest.raises(InputError, match="reference"):
        snap_frame([np.vstack([p, p + 1])], prep, [SnakeParams()], [ref])
    with pytest.raises(InputError, match="visibility"):
        snap_frame([p], prep, [SnakeParams()], [ref], [np.ones(3, bool)])
    with pytest.raises(InputError, match="propagation"):
        SnakeParams(propagation="teleport")
    with pytest.raises(InputError, match="lengthMode"):
        SnakeParams(length_mode="golden")
    with pytest.raises(InputError, match="gravityDirection"):
        SnakeParams(gravity=1.0, gravity_direction=(0, 0))
