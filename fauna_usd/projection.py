"""The image plane: orthographic mapping between plate pixels and world.

World Z is the plate normal (paper section 3.1), so projection drops Z. The
plate is centred on the world Z axis. Pixels: x right, y down, origin at the
top-left corner of the top-left pixel (pixel (0, 0) has its centre at
(0.5, 0.5)). World: X right, Y up, units of the stage. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class ImagePlane:
    """Orthographic plate of ``width`` x ``height`` pixels.

    Parameters
    ----------
    width, height : int
        Plate size, pixels.
    units_per_pixel : float
        World units covered by one pixel.
    """

    width: int
    height: int
    units_per_pixel: float

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise InputError(f"plate size must be positive, got {self.width}x{self.height}")
        if not self.units_per_pixel > 0:
            raise InputError(f"units per pixel must be positive, got {self.units_per_pixel}")

    def pixels_to_world(self, px: np.ndarray, z: float | np.ndarray = 0.0) -> np.ndarray:
        """World points ``(..., 3)`` of pixel positions ``(..., 2)`` at depth ``z``."""
        px = np.asarray(px, dtype=float)
        s = self.units_per_pixel
        x = (px[..., 0] - 0.5 * self.width) * s
        y = (0.5 * self.height - px[..., 1]) * s
        return np.stack([x, y, np.broadcast_to(z, x.shape)], axis=-1)

    def world_to_pixels(self, p: np.ndarray) -> np.ndarray:
        """Pixel positions ``(..., 2)`` of world points ``(..., 2 or 3)`` (Z dropped)."""
        p = np.asarray(p, dtype=float)
        s = self.units_per_pixel
        return np.stack([p[..., 0] / s + 0.5 * self.width, 0.5 * self.height - p[..., 1] / s], axis=-1)

    def contains(self, px: np.ndarray) -> np.ndarray:
        """Whether pixel positions ``(..., 2)`` lie inside the plate."""
        px = np.asarray(px, dtype=float)
        return (
            (px[..., 0] >= 0) & (px[..., 0] <= self.width) & (px[..., 1] >= 0) & (px[..., 1] <= self.height)
        )

    @property
    def world_size(self) -> tuple[float, float]:
        """Plate width and height in world units."""
        return self.width * self.units_per_pixel, self.height * self.units_per_pixel
