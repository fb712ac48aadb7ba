"""The snap's batched evaluations (fauna_usd.contours.search.search_snakes,
fauna_usd.contours.snap.side_weights, snap_static) give the numbers of the
snake-by-snake ones bitwise: batching only changes how many numpy calls the
samples take. Generated scene of tests/test_contours_search.py; pixels x
right, y down, origin at the top-left corner."""

import numpy as np
from test_contours_search import PREP, X_EDGE, learned, on_edge, scene

from fauna_usd.contours import SnakeParams, snap_frame
from fauna_usd.contours.search import search_along_normals, search_snakes
from fauna_usd.contours.snap import side_weights
from fauna_usd.prep import prepare


def _snakes():
    """Three snakes: two off the edge by different amounts, one of another strip width."""
    p, q = SnakeParams(), SnakeParams(side_sigma=0.15)
    ref_p, ref_q = learned(p), learned(q)
    wide = type(ref_q)(
        **{**ref_q.__dict__, "sides": type(ref_q.sides)(**{**ref_q.sides.__dict__, "width": 6.0})}
    )
    pts = [on_edge(X_EDGE + 7.0), on_edge(X_EDGE - 5.0), on_edge(X_EDGE + 3.0)]
    return pts, [p, q, q], [ref_p, ref_q, wide]


def test_all_snakes_searched_together_equal_each_searched_alone():
    prep = prepare(scene(x_bg=X_EDGE + 5.0), PREP)
    pts, prm, refs = _snakes()
    vis = [None, np.arange(len(pts[1])) % 3 > 0, None]
    together = search_snakes(pts, prep, prm, refs, vis)
    for k in range(3):
        alone = search_along_normals(pts[k], prep, prm[k], refs[k], visible=vis[k])
        np.testing.assert_array_equal(together[k][0], alone[0])
        np.testing.assert_array_equal(together[k][1], alone[1])
    assert np.abs(together[0][0][:, 0] - X_EDGE).max() < 1.5  # and it did move the first snake from 7 px off


def test_side_weights_of_all_snakes_equal_each_alone_and_the_snap_does_not_depend_on_its_company():
    prep = prepare(scene(), PREP)
    pts, prm, refs = _snakes()
    pts[0] = on_edge(X_EDGE + 0.5)  # on the edge: the weights vary across it
    offsets = np.arange(-1.5, 1.5 + 1e-9, 0.25)
    together = side_weights(pts, prep, prm, refs, offsets)
    for k in range(3):
        np.testing.assert_array_equal(
            together[k], side_weights([pts[k]], prep, [prm[k]], [refs[k]], offsets)[0]
        )
    assert np.ptp(together[0]) > 0.1  # the side term does act
    snapped = snap_frame(pts, prep, prm, refs)
    for k in range(3):
        np.testing.assert_array_equal(snapped[k], snap_frame([pts[k]], prep, [prm[k]], [refs[k]])[0])


def test_a_snake_without_the_side_term_snaps_the_same_beside_side_snakes():
    # Beside side-term snakes the plain intensity force is taken at the other snake's
    # points only (snap_static.plain_points); alone, at every point: the same numbers.
    prep = prepare(scene(x_bg=X_EDGE + 5.0), PREP)
    pts, prm, refs = _snakes()
    plain = SnakeParams(side=0.0, search=0.0)
    pts.append(on_edge(X_EDGE - 2.0))
    prm.append(plain)
    refs.append(learned(plain))
    snapped = snap_frame(pts, prep, prm, refs)
    for k in range(len(pts)):
        np.testing.assert_array_equal(snapped[k], snap_frame([pts[k]], prep, [prm[k]], [refs[k]])[0])
    assert np.abs(snapped[3][:, 0] - X_EDGE).max() < 1.0  # the plain snake did find the edge
