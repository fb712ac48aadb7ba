"""Tests of fauna_usd.prep: the preprocessing chain on generated images."""

import numpy as np
import pytest

from fauna_usd.errors import InputError
from fauna_usd.prep import PrepSettings, prepare


def step_image(x_edge=40, w=80, h=40, lo=0.2, hi=0.8):
    img = np.full((h, w, 3), lo, np.float32)
    img[:, x_edge:] = hi
    return img


def test_gradient_energy_peaks_on_the_step_edge():
    p = prepare(step_image(), PrepSettings(blur_sigma=1.5))
    profile = p.energy[20]
    # the edge lies between pixel columns 39 and 40 (x = 40.0)
    assert int(np.argmax(profile)) in (39, 40)
    assert profile.max() == pytest.approx(1.0)
    assert profile[5] < 0.01 and profile[75] < 0.01


def test_canny_energy_has_a_slope_around_the_edge():
    p = prepare(step_image(), PrepSettings(edges="canny", blur_sigma=2.0))
    profile = p.energy[20]
    assert int(np.argmax(profile)) in (39, 40)
    assert 0 < profile[37] < profile[38] < profile.max()  # blurred: a slope to climb


def test_none_edges_is_the_intensity():
    p = prepare(step_image(), PrepSettings(edges="none", blur_sigma=0))
    assert p.energy[0, 0] == pytest.approx(0.2 / 0.8)  # normalised by the max 0.8
    np.testing.assert_allclose(p.intensity[:, :40], 0.2, atol=1e-6)


def test_levels_and_gamma_map_intensity():
    img = np.full((4, 4, 3), 0.5, np.float32)
    p = prepare(img, PrepSettings(blur_sigma=0, levels=(0.25, 0.75), gamma=2.0))
    assert p.intensity[0, 0] == pytest.approx(0.5**0.5, abs=1e-5)
    p = prepare(img, PrepSettings(blur_sigma=0, levels=(0.0, 0.4)))
    assert p.intensity[0, 0] == pytest.approx(1.0)  # clipped


def test_median_removes_salt_noise_and_blur_does_not():
    rng = np.random.default_rng(3)
    img = np.full((40, 40, 3), 0.3, np.float32)
    salt = rng.random((40, 40)) < 0.05
    img[salt] = 1.0
    med = prepare(img, PrepSettings(median=3, blur_sigma=0, edges="none"))
    assert np.abs(med.intensity[2:-2, 2:-2] - 0.3).max() < 1e-5
    big = prepare(img, PrepSettings(median=7, blur_sigma=0, edges="none"))  # uint8 path
    assert np.abs(big.intensity[4:-4, 4:-4] - 0.3).max() < 1 / 255 + 1e-6
    blur = prepare(img, PrepSettings(median=0, blur_sigma=1.0, edges="none"))
    assert np.abs(blur.intensity - 0.3).max() > 0.05


def test_colour_sources_and_hue_unit():
    img = np.zeros((2, 6, 3), np.float32)
    img[:, 0:2] = (1, 0, 0)
    img[:, 2:4] = (0, 1, 0)
    img[:, 4:6] = (0, 0, 1)
    p = prepare(img, PrepSettings(blur_sigma=0, edges="none"))
    np.testing.assert_allclose(p.hue[0, [0, 2, 4]], [0, 120, 240], atol=1e-3)
    for color, expect in (
        ("red", [1, 0, 0]),
        ("green", [0, 1, 0]),
        ("blue", [0, 0, 1]),
        ("value", [1, 1, 1]),
    ):
        q = prepare(img, PrepSettings(color=color, blur_sigma=0, edges="none"))
        np.testing.assert_allclose(q.intensity[0, [0, 2, 4]], expect, atol=1e-6)
    grey = prepare(img, PrepSettings(blur_sigma=0, edges="none"))
    np.testing.assert_allclose(grey.intensity[0, [0, 2, 4]], [0.299, 0.587, 0.114], atol=2e-3)
    assert grey.grey.dtype == np.uint8


def test_dancer_chain_is_expressible():
    """Section 4: 'median filter, edge detection, greyscale, and intensity adjustment'."""
    rng = np.random.default_rng(0)
    img = step_image() + rng.normal(0, 0.05, (40, 80, 3)).astype(np.float32)
    s = PrepSettings(color="grey", median=5, levels=(0.1, 0.9), gamma=1.2, edges="gradient")
    p = prepare(img, s)
    assert int(np.argmax(p.energy[10:30].mean(axis=0))) in (39, 40)


def test_settings_are_validated():
    with pytest.raises(InputError, match="median"):
        PrepSettings(median=4)
    with pytest.raises(InputError, match="levels"):
        PrepSettings(levels=(0.8, 0.2))
    with pytest.raises(InputError, match="color"):
        PrepSettings(color="hue")
    with pytest.raises(InputError, match="edges"):
        PrepSettings(edges="sobel")
    with pytest.raises(InputError, match="gamma"):
        PrepSettings(gamma=0)
    with pytest.raises(InputError, match="shape"):
        prepare(np.zeros((10, 10)))
    bad = np.zeros((8, 8, 3), np.float32)
    bad[2, 2, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        prepare(bad)


def test_flat_image_gives_zero_energy_not_nan():
    p = prepare(np.full((10, 10, 3), 0.4, np.float32))
    assert np.all(np.isfinite(p.energy)) and p.energy.max() < 1e-3
