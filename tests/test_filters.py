"""Motion-curve filters: the paper's mean filter and filtering on the rotation group."""

import numpy as np
import pytest

from fauna_usd import rotations as rot
from fauna_usd.errors import InputError
from fauna_usd.filters import (
    filter_rotations,
    filter_rotations_componentwise,
    filter_translations,
    gaussian_weights,
    make_weights,
    mean_weights,
    savgol_weights,
)


def test_weights():
    assert np.allclose(mean_weights(5), 0.2)
    assert gaussian_weights(2.0).sum() == pytest.approx(1.0)
    w = savgol_weights(7, 2)
    x = np.arange(-3, 4)
    assert w.sum() == pytest.approx(1.0) and w @ x**2 == pytest.approx(0.0, abs=1e-12)
    for bad in (
        lambda: mean_weights(4),
        lambda: gaussian_weights(0),
        lambda: savgol_weights(5, 5),
        lambda: make_weights("median"),
    ):
        with pytest.raises(InputError):
            bad()


def test_mean_filter_keeps_lines_and_reduces_noise():
    rng = np.random.default_rng(0)
    t = np.arange(100.0)
    line = np.stack([t * 0.1, -t * 0.05, np.ones_like(t)], axis=1)
    np.testing.assert_allclose(filter_translations(line, mean_weights(5)), line, atol=1e-12)
    noisy = line + rng.normal(scale=0.1, size=line.shape)
    err_before = np.abs(noisy - line).mean()
    err_after = np.abs(filter_translations(noisy, mean_weights(5)) - line).mean()
    assert err_after < 0.55 * err_before


def test_rotation_filter_is_sign_blind_and_denoises():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 2.0, 80)
    clean = rot.from_axis_angle(np.tile([0.3, 1.0, 0.2], (80, 1)), t)  # steady turn
    noisy = rot.multiply(clean, rot.from_rotvec(rng.normal(scale=0.05, size=(80, 3))))
    flipped = noisy * np.where(rng.random(80) < 0.5, -1.0, 1.0)[:, None]
    w = gaussian_weights(2.0)
    a = filter_rotations(noisy, w)
    b = filter_rotations(flipped, w)
    assert np.all(rot.angle_between(a, b) < 1e-9)
    before = rot.angle_between(noisy, clean).mean()
    after = rot.angle_between(a, clean)[5:-5].mean()
    assert after < 0.5 * before
    # A steady turn stays a steady turn (no lag in the interior).
    smooth = filter_rotations(clean, w)
    assert rot.angle_between(smooth, clean)[8:-8].max() < 1e-6
    # Component-wise filtering of quaternions with flipped signs is wrong without continuity;
    # with it, it agrees closely for small noise.
    c = filter_rotations_componentwise(flipped, w)
    assert rot.angle_between(c, a).max() < 0.01
