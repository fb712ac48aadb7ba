"""Image preparation for the fauna snakes (paper section 3: "blurring, edge
detection, and intensity mapping can be used initially to clarify image
content").

One chain, applied in the documented order of the FaunaImagePlane
``fauna:prep:*`` attributes (schemas/schema.usda):

1. ``color``: the intensity image is made from luma ("grey"), HSV value
   ("value") or one channel ("red", "green", "blue");
2. ``median``: median filter of that aperture (pixels, odd; 0 or 1: off);
3. ``blur_sigma``: Gaussian blur, standard deviation in pixels (0: off);
4. ``levels`` then ``gamma``: intensity mapping, ``(i - lo) / (hi - lo)``
   clipped to 0..1, then ``** (1 / gamma)``;
5. ``edges``: the energy image the intensity force climbs: "gradient"
   (Sobel gradient magnitude), "canny" (Canny edges blurred by
   ``blur_sigma`` so they have a slope) or "none" (the intensity itself).

A matte, when the frame has one, adds its boundary to the energy
(:func:`add_matte_edges`, weight ``matte_weight``): the snakes then prefer
the subject's outline over background edges.

The dancer of section 4 ("median filter, edge detection, greyscale, and
intensity adjustment") is ``PrepSettings(color="grey", median=5,
levels=(0.1, 0.9), edges="gradient")``.

Images are OpenCV-style arrays indexed ``[row, col]`` = ``[y, x]``; the hue
channel is in degrees, 0..360, circular (red 0, green 120, blue 240).
Pure numpy + OpenCV, no USD.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from .errors import InputError

COLORS = ("grey", "value", "red", "green", "blue")
EDGES = ("none", "gradient", "canny")
#: Smallest energy peak that is normalised to 1 (intensity units, or per pixel
#: for gradients); below it the energy is divided by this floor instead.
ENERGY_FLOOR = 1e-3


@dataclass(frozen=True)
class PrepSettings:
    """Preprocessing settings, one field per ``fauna:prep:*`` attribute.

    Parameters
    ----------
    color : {"grey", "value", "red", "green", "blue"}
        Source of the intensity image (``fauna:prep:color``).
    median : int
        Median aperture in pixels, odd; 0 or 1 turns it off (``fauna:prep:median``).
    blur_sigma : float
        Gaussian standard deviation in pixels; 0 turns it off (``fauna:prep:blurSigma``).
    levels : (float, float)
        Input black and white points as fractions of full scale (``fauna:prep:levels``).
    gamma : float
        Output = input ** (1 / gamma) after the levels (``fauna:prep:gamma``).
    edges : {"none", "gradient", "canny"}
        Energy image kind (``fauna:prep:edges``).
    canny_thresholds : (float, float)
        Canny hysteresis thresholds on the 0..255 scale (``fauna:prep:cannyThresholds``).
    matte_weight : float
        Weight of a matte's boundary in the energy, relative to the frame's
        strongest image edge (``fauna:prep:matteWeight``, >= 0; 0: mattes are
        not used; see :func:`add_matte_edges`).
    """

    color: str = "grey"
    median: int = 0
    blur_sigma: float = 1.0
    levels: tuple = (0.0, 1.0)
    gamma: float = 1.0
    edges: str = "gradient"
    canny_thresholds: tuple = (50.0, 150.0)
    matte_weight: float = 1.0

    def __post_init__(self):
        if self.color not in COLORS:
            raise InputError(f"fauna:prep:color: got {self.color!r}, expected one of {COLORS}")
        if self.edges not in EDGES:
            raise InputError(f"fauna:prep:edges: got {self.edges!r}, expected one of {EDGES}")
        m = int(self.median)
        if m != self.median or m < 0 or (m > 1 and m % 2 == 0):
            raise InputError(
                f"fauna:prep:median: got {self.median!r}, expected 0, 1 or an odd aperture in pixels"
            )
        if not (np.isfinite(self.blur_sigma) and self.blur_sigma >= 0):
            raise InputError(f"fauna:prep:blurSigma: got {self.blur_sigma!r}, expected >= 0 pixels")
        lo, hi = (float(v) for v in self.levels)
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise InputError(
                f"fauna:prep:levels: got {tuple(self.levels)!r}, expected (black, white) with black < white"
            )
        if not (np.isfinite(self.gamma) and self.gamma > 0):
            raise InputError(f"fauna:prep:gamma: got {self.gamma!r}, expected > 0")
        t0, t1 = (float(v) for v in self.canny_thresholds)
        if not (0 <= t0 <= t1):
            raise InputError(
                f"fauna:prep:cannyThresholds: got {tuple(self.canny_thresholds)!r}, "
                "expected 0 <= low <= high on the 0..255 scale"
            )
        if not (np.isfinite(self.matte_weight) and self.matte_weight >= 0):
            raise InputError(f"fauna:prep:matteWeight: got {self.matte_weight!r}, expected >= 0")


@dataclass(frozen=True)
class Prepared:
    """One prepared frame. All arrays ``(H, W)`` float32, indexed ``[y, x]``.

    Attributes
    ----------
    intensity : ndarray
        The intensity image after steps 1-4, 0..1.
    energy : ndarray
        What the intensity force climbs (step 5), normalised so its maximum
        is 1 (nearly 0 everywhere on a flat image, see ``ENERGY_FLOOR``), so
        force weights do not depend on the footage's contrast.
    hue : ndarray
        HSV hue of the unfiltered frame, degrees 0..360, circular.
    saturation : ndarray
        HSV saturation 0..1 (hue is meaningless where it is near 0).
    grey : ndarray
        uint8 luma of the unfiltered frame, for optical flow.
    """

    intensity: np.ndarray
    energy: np.ndarray
    hue: np.ndarray
    saturation: np.ndarray
    grey: np.ndarray

    @property
    def grey_u8(self) -> np.ndarray:
        """Alias of :attr:`grey` (uint8 luma for optical flow)."""
        return self.grey

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` in pixels."""
        return self.energy.shape


def _check_rgb(rgb) -> np.ndarray:
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 2 or a.shape[1] < 2:
        raise InputError(f"expected an RGB frame (H, W, 3) with H, W >= 2, got shape {a.shape}")
    a = a.astype(np.float32, copy=False)
    if not np.all(np.isfinite(a)):
        raise InputError("the RGB frame holds NaN or infinite values")
    return np.clip(a, 0.0, 1.0)


def _median(img: np.ndarray, k: int) -> np.ndarray:
    if k <= 1:
        return img
    if k <= 5:  # OpenCV filters float32 only up to aperture 5
        return cv2.medianBlur(img, k)
    q = np.round(img * 255.0).astype(np.uint8)
    return cv2.medianBlur(q, k).astype(np.float32) / 255.0


def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return img
    return cv2.GaussianBlur(
        img, (0, 0), sigmaX=float(sigma), sigmaY=float(sigma), borderType=cv2.BORDER_REFLECT
    )


def prepare(rgb: np.ndarray, settings: PrepSettings = PrepSettings()) -> Prepared:
    """Run the preprocessing chain on one frame.

    Parameters
    ----------
    rgb : ndarray (H, W, 3) float
        The frame, RGB, 0..1 (values outside are clipped).
    settings : PrepSettings
        The chain; see the module docstring for the order.

    Returns
    -------
    Prepared
        Intensity, edge energy, hue (degrees), saturation and uint8 grey.

    Raises
    ------
    fauna_usd.errors.InputError
        On a malformed frame (shape, NaN).
    """
    rgb = _check_rgb(rgb)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)  # float32: H in degrees 0..360, S, V 0..1
    grey_f = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    if settings.color == "grey":
        img = grey_f
    elif settings.color == "value":
        img = hsv[..., 2]
    else:
        img = rgb[..., ("red", "green", "blue").index(settings.color)]
    img = np.ascontiguousarray(img, dtype=np.float32)
    img = _median(img, int(settings.median))
    img = _blur(img, settings.blur_sigma)
    lo, hi = (float(v) for v in settings.levels)
    img = np.clip((img - lo) / (hi - lo), 0.0, 1.0)
    if settings.gamma != 1.0:
        img = img ** (1.0 / float(settings.gamma))
    img = img.astype(np.float32)
    if settings.edges == "none":
        energy = img.copy()
    elif settings.edges == "gradient":
        gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REFLECT) / 8.0
        gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REFLECT) / 8.0
        energy = np.sqrt(gx * gx + gy * gy)
    else:
        q = np.round(img * 255.0).astype(np.uint8)
        t0, t1 = (float(v) for v in settings.canny_thresholds)
        energy = _blur(cv2.Canny(q, t0, t1).astype(np.float32) / 255.0, settings.blur_sigma)
    # Normalise to a maximum of 1; a peak below ENERGY_FLOOR is numerical
    # noise of a flat image (not amplified: divided by the floor instead).
    energy = (energy / max(float(energy.max()), ENERGY_FLOOR)).astype(np.float32)
    hue = np.mod(hsv[..., 0], 360.0).astype(np.float32)
    grey = np.round(grey_f * 255.0).astype(np.uint8)
    return Prepared(
        intensity=img, energy=energy, hue=hue, saturation=hsv[..., 1].astype(np.float32), grey=grey
    )


def add_matte_edges(prepared: Prepared, matte: np.ndarray | None, settings: PrepSettings) -> Prepared:
    """Add a matte's boundary to the edge energy of a prepared frame.

    The matte (1 subject, 0 background) is blurred by ``blur_sigma`` (at
    least 1 px, so its edge has a slope the snakes can climb) and its Sobel
    gradient magnitude taken, scaled so that a hard 0-to-1 step gives 1 at
    the edge (the peak of a unit step's blurred derivative is
    ``1 / (sigma sqrt(2 pi))`` per pixel): a soft or partial matte edge
    counts less. The energy becomes ``E + matte_weight * M``, normalised to
    a maximum of 1 again. With the default weight 1 the matte's outline is
    as strong as the frame's strongest image edge, so where the subject's
    own edge is weak the snakes still find her outline, and a background
    edge (no matte boundary under it) loses to it.

    Parameters
    ----------
    prepared : Prepared
        :func:`prepare`'s result for the frame.
    matte : ndarray (H, W) or None
        The frame's matte, 0..1; None (or weight 0) returns ``prepared`` unchanged.
    settings : PrepSettings
        ``matte_weight`` and ``blur_sigma``.

    Raises
    ------
    fauna_usd.errors.InputError
        When the matte's shape is not the frame's.
    """
    w = float(settings.matte_weight)
    if matte is None or w == 0.0:
        return prepared
    m = np.asarray(matte, dtype=np.float32)
    if m.shape != prepared.energy.shape:
        raise InputError(f"the matte is {m.shape[::-1]} (W, H), expected {prepared.energy.shape[::-1]}")
    sigma = max(float(settings.blur_sigma), 1.0)
    m = _blur(np.clip(m, 0.0, 1.0), sigma)
    gx = cv2.Sobel(m, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8.0
    gy = cv2.Sobel(m, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8.0
    edge = np.sqrt(gx * gx + gy * gy) * (sigma * np.sqrt(2.0 * np.pi))
    energy = prepared.energy + w * np.minimum(edge, 1.0)
    energy = (energy / max(float(energy.max()), ENERGY_FLOOR)).astype(np.float32)
    return dataclasses.replace(prepared, energy=energy)
