"""The search along the normals before snapping (fauna_usd.contours.search) on
generated images that are hard the way real footage is: a carry that left the
snake several pixels off the subject's edge on a patch with no edge (a blue
screen), a stronger background edge parallel to the subject's a few pixels
away, an occluder over part of the contour. Truth is analytic (the drawn edge
at x = X_EDGE); pixels x right, y down, origin at the top-left corner."""

import numpy as np
import pytest

from fauna_usd.contours import Reference, SnakeParams, snap_frame
from fauna_usd.contours.search import search_along_normals
from fauna_usd.errors import InputError
from fauna_usd.prep import PrepSettings, prepare

H, W = 90, 140
PREP = PrepSettings(blur_sigma=1.0)
SUBJECT = (0.08, 0.08, 0.1)  # a dark costume
SCREEN = (0.1, 0.2, 0.85)  # a blue screen
X_EDGE = 60.0
YS = np.linspace(15, 75, 11)  # 6 px apart, like the benchmarks' snakes


def scene(x_edge=X_EDGE, x_bg=None, occluder=None, noise=0.01, seed=0):
    """RGB: the subject left of ``x_edge`` on a blue screen; with ``x_bg`` a
    grey background stripe from there on (a stronger edge, parallel); with
    ``occluder`` (y0, y1) a mid-grey bar across the edge over those rows."""
    col = np.arange(W, dtype=float)[None, :, None]
    inside = np.clip(x_edge - col, 0, 1)
    img = inside * np.asarray(SUBJECT) + (1 - inside) * np.asarray(SCREEN)
    img = np.broadcast_to(img, (H, W, 3)).copy()
    if x_bg is not None:
        stripe = np.clip(col - x_bg, 0, 1)
        img = img * (1 - stripe) + stripe * 0.95
    if occluder is not None:
        img[occluder[0] : occluder[1], int(x_edge) - 15 : int(x_edge) + 15] = 0.5
    img = img + np.random.default_rng(seed).normal(0, noise, img.shape)
    return np.clip(img, 0, 1).astype(np.float32)


def on_edge(x):
    """A snake walking down the edge: the subject (x < edge) is on its right on screen."""
    return np.stack([np.full_like(YS, x), YS], axis=1)


def learned(params):
    prep0 = prepare(scene(), PREP)
    return Reference.from_points(on_edge(X_EDGE), prep0, params=params, inside="left")


@pytest.mark.parametrize("off", [-9.0, 9.0, 14.0])
def test_a_snake_carried_off_the_edge_onto_a_flat_patch_finds_it_again(off):
    """Carried ``off`` px off the edge onto the flat costume or blue screen
    (no edge under it): the paper's snap cannot climb back (no gradient
    there); the search finds the edge within its band (4 spacings = 24 px)."""
    prep = prepare(scene(), PREP)
    start = on_edge(X_EDGE + off)
    paper = SnakeParams(side=0.0)
    stuck = snap_frame([start], prep, [paper], [Reference.from_points(on_edge(X_EDGE), prep)])[0]
    assert np.all(np.abs(stuck[:, 0] - X_EDGE) > 4.0)  # control: the task is not trivial
    p = SnakeParams()
    got = snap_frame([start], prep, [p], [learned(p)])[0]
    assert np.all(np.abs(got[:, 0] - X_EDGE) < 1.0)


def test_a_stronger_background_edge_nearby_does_not_take_the_snake():
    """A bright background stripe 5 px beyond the subject's edge (a stronger
    edge, same orientation); the snake starts 7 px out, just past it: the search
    takes the edge whose sides look like the learned ones."""
    prep = prepare(scene(x_bg=X_EDGE + 5.0), PREP)
    p = SnakeParams()
    paper = snap_frame(
        [on_edge(X_EDGE + 7.0)], prep, [SnakeParams(side=0.0)], [Reference.from_points(on_edge(60), prep)]
    )[0]
    assert np.all(np.abs(paper[:, 0] - (X_EDGE + 5.0)) < 1.5)  # control: the paper's snap takes it
    got = snap_frame([on_edge(X_EDGE + 7.0)], prep, [p], [learned(p)])[0]
    assert np.all(np.abs(got[:, 0] - X_EDGE) < 1.0)


def test_an_occluder_over_the_edge_does_not_pull_the_snake_off_it():
    """A grey bar covers the edge over rows 35..55 (three or four points): their
    sides do not match, so they follow their neighbours' offsets (the smoothness
    cost) instead of the bar's edges, and the rest stays on the edge."""
    prep = prepare(scene(occluder=(35, 55)), PREP)
    p = SnakeParams()
    got, score = search_along_normals(on_edge(X_EDGE + 6.0), prep, p, learned(p))
    assert np.all(np.abs(got[:, 0] - X_EDGE) < 1.0)
    covered = (YS > 35) & (YS < 55)
    assert covered.sum() >= 3 and np.all(score[covered] < 0.5 * score[~covered].min())


def test_no_search_without_learned_sides_or_with_band_zero():
    prep = prepare(scene(), PREP)
    start = on_edge(X_EDGE + 9.0)
    off = SnakeParams(search=0.0)
    np.testing.assert_array_equal(search_along_normals(start, prep, off, learned(off))[0], start)
    p = SnakeParams()
    plain = Reference.from_points(on_edge(X_EDGE), prep)  # no sides learned
    np.testing.assert_array_equal(search_along_normals(start, prep, p, plain)[0], start)


@pytest.mark.parametrize("bad", [-1.0, 65.0, float("nan")])
def test_bad_search_band_is_refused(bad):
    with pytest.raises(InputError, match="fauna:searchBand"):
        SnakeParams(search=bad)


def test_points_that_slid_along_the_edge_are_spread_back_to_the_reference_spacing():
    """Points bunched at one end of a straight edge (they slid along it) go back to
    the reference's spacing ratios at the present length, still on the edge, after
    three snapping iterations; the paper's length force (keep_spacing off) has moved
    them less than a pixel an iteration and is still far from it then."""
    prep = prepare(scene(), PREP)
    ref = learned(SnakeParams())
    ys = np.concatenate([[15.0], 15.0 + np.cumsum(np.linspace(1.0, 10.0, len(YS) - 1))])
    ys = 15.0 + (ys - 15.0) * (60.0 / (ys[-1] - 15.0))  # same ends as YS, bunched at the top
    slid = np.stack([np.full_like(ys, X_EDGE), ys], axis=1)
    got = snap_frame([slid], prep, [SnakeParams()], [ref], max_iterations=3)[0]
    np.testing.assert_allclose(np.diff(got[:, 1]), np.diff(YS), atol=0.2)
    assert np.all(np.abs(got[:, 0] - X_EDGE) < 0.5)
    paper = SnakeParams(side=0.0, keep_spacing=False)
    kept = snap_frame(
        [slid], prep, [paper], [Reference.from_points(on_edge(X_EDGE), prep)], max_iterations=3
    )[0]
    assert np.abs(np.diff(kept[:, 1]) - np.diff(YS)).max() > 2.0
