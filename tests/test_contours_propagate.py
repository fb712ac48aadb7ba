"""Carrying snakes across frames (section 3.2) and moving them."""

import cv2
import numpy as np
import pytest

from fauna_usd.contours import (
    extrapolate,
    flow,
    initial_points,
    interpolate,
    move_point,
    move_rigid,
    rigid_fit,
)
from fauna_usd.contours.propagate import rotate
from fauna_usd.errors import InputError

SHAPE = np.array([[0.0, 0.0], [10, 2], [18, 9], [22, 20], [20, 31]])


def pose(shape, angle, t):
    return rotate(shape - shape.mean(axis=0), angle) + shape.mean(axis=0) + t


def test_rigid_fit_recovers_rotation_and_translation():
    dst = pose(SHAPE, 0.7, np.array([5.0, -3.0]))
    angle, cs, cd = rigid_fit(SHAPE, dst)
    assert angle == pytest.approx(0.7)
    np.testing.assert_allclose(rotate(SHAPE - cs, angle) + cd, dst, atol=1e-12)


def test_rigid_interpolation_is_a_rotation_plus_translation():
    p0 = pose(SHAPE, 0.0, np.zeros(2))
    p1 = pose(SHAPE, 1.2, np.array([30.0, 10.0]))
    mid = interpolate(p0, 10, p1, 20, 15, rigid=True)
    np.testing.assert_allclose(mid, pose(SHAPE, 0.6, np.array([15.0, 5.0])), atol=1e-9)
    lin = interpolate(p0, 10, p1, 20, 15, rigid=False)
    np.testing.assert_allclose(lin, 0.5 * (p0 + p1))
    # the linear blend shrinks a rotating shape; the rigid one keeps it
    d = lambda p: np.linalg.norm(p[0] - p[-1])
    assert d(lin) < d(p0) - 0.5
    assert d(mid) == pytest.approx(d(p0))
    np.testing.assert_allclose(interpolate(p0, 10, p1, 20, 20, rigid=True), p1, atol=1e-9)


def test_extrapolation_continues_the_motion():
    a = pose(SHAPE, 0.1, np.array([1.0, 2.0]))
    b = pose(SHAPE, 0.3, np.array([4.0, 3.0]))
    c = pose(SHAPE, 0.5, np.array([7.0, 4.0]))
    np.testing.assert_allclose(extrapolate(a, b, rigid=True), c, atol=1e-9)
    np.testing.assert_allclose(extrapolate(a, b), 2 * b - a)


def _textured(rng, w=120, h=90):
    img = rng.random((h // 4, w // 4)).astype(np.float32)
    img = cv2.resize(img, (w, h), interpolation=cv2.INTER_CUBIC)
    return np.clip(img * 255, 0, 255).astype(np.uint8)


def test_flow_follows_a_translated_texture():
    rng = np.random.default_rng(2)
    big = _textured(rng, 160, 120)
    prev = big[10:100, 10:130].copy()
    cur = big[8:98, 13:133].copy()  # content moves by (-3, +2) pixels
    pts = np.array([[40.0, 30.0], [60.5, 45.0], [80.0, 60.0]])
    out, ok = flow(pts, prev, cur)
    assert ok.all()
    np.testing.assert_allclose(out - pts, np.tile([-3.0, 2.0], (3, 1)), atol=0.15)
    rigid, _ = flow(pts, prev, cur, rigid=True)
    np.testing.assert_allclose(rigid - pts, np.tile([-3.0, 2.0], (3, 1)), atol=0.15)
    with pytest.raises(InputError, match="uint8"):
        flow(pts, prev.astype(np.float32), cur)


def test_user_points_always_win_and_fallbacks_are_documented():
    user = {0: SHAPE, 5: SHAPE + 50}
    tracked = {1: SHAPE + 1, 2: SHAPE + 2}
    for mode in ("copy", "interpolate", "extrapolate", "flow"):
        p, src = initial_points(5, mode, tracked=tracked, user=user)
        assert src == "user"
        np.testing.assert_array_equal(p, SHAPE + 50)
    p, src = initial_points(3, "copy", tracked=tracked, user=user)
    assert src == "copy" and np.allclose(p, SHAPE + 2)
    p, src = initial_points(3, "extrapolate", tracked=tracked, user=user)
    assert src == "extrapolate" and np.allclose(p, SHAPE + 3)
    p, src = initial_points(3, "interpolate", tracked=tracked, user=user)
    assert src == "interpolate" and np.allclose(p, SHAPE + 2 + (48 / 3))
    p, src = initial_points(3, "flow", tracked=tracked, user=user)  # no images
    assert src == "copy"
    p, src = initial_points(8, "interpolate", tracked={}, user=user)  # no later user frame
    assert src == "copy" and np.allclose(p, SHAPE + 50)
    assert initial_points(-1, "copy", tracked=tracked, user=user) == (None, "none")
    with pytest.raises(InputError, match="propagation"):
        initial_points(3, "warp", tracked=tracked, user=user)


def test_moves():
    p = np.array([[0.0, 0.0], [10.0, 0.0]])
    np.testing.assert_allclose(move_rigid(p, (2, 3)), p + [2, 3])
    r = move_rigid(p, (0, 0), 90.0)  # about the centroid (5, 0); +90: +x toward +y
    np.testing.assert_allclose(r, [[5, -5], [5, 5]], atol=1e-12)
    np.testing.assert_allclose(move_point(p, 1, (7, 8)), [[0, 0], [7, 8]])
    with pytest.raises(InputError, match="index"):
        move_point(p, 2, (0, 0))
    with pytest.raises(InputError, match="finite"):
        move_rigid(p, (np.nan, 0))
