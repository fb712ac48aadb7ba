"""Orthographic pixel <-> world mapping of the plate."""

import numpy as np
import pytest

from fauna_usd.errors import InputError
from fauna_usd.projection import ImagePlane


def test_corners_and_round_trip():
    p = ImagePlane(640, 480, 0.005)
    np.testing.assert_allclose(p.pixels_to_world([0, 0]), [-1.6, 1.2, 0.0])
    np.testing.assert_allclose(p.pixels_to_world([640, 480]), [1.6, -1.2, 0.0])
    np.testing.assert_allclose(p.pixels_to_world([320, 240]), [0, 0, 0])
    px = np.random.default_rng(0).uniform(0, 640, size=(20, 2))
    np.testing.assert_allclose(p.world_to_pixels(p.pixels_to_world(px, z=3.0)), px)
    assert p.contains([[1, 1], [700, 1]]).tolist() == [True, False]


def test_bad_plane():
    with pytest.raises(InputError):
        ImagePlane(0, 10, 1.0)
    with pytest.raises(InputError):
        ImagePlane(10, 10, -1.0)
