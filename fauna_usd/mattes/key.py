"""A blue- or green-screen keyer: colour difference, an Otsu threshold, OpenCV clean-up.

The screen-ness of a pixel is the classic colour difference: its screen
channel minus the larger of the other two (``B - max(R, G)`` for a blue
screen, ``G - max(R, B)`` for green), in 0..1 on RGB 0..1; the screen is
where it exceeds a threshold. The threshold is not a constant: by default it
is Otsu's (``cv2.threshold`` with ``THRESH_OTSU``) over the colour
difference of a few frames of the shot together (:func:`key_threshold`), so
it adapts to the screen's lighting. Then the subject (everything that is
not screen) is opened with an elliptical kernel of ``open_px`` pixels and
connected regions smaller than ``min_area`` of the frame are dropped
(``cv2.connectedComponentsWithStats``): specks of noise on the screen.

A dark subject in front of the screen keys as long as it is less saturated
toward the screen colour than the screen itself (a dark blue suit on a lit
blue screen: its colour difference is small because its blue is small).
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import InputError

SCREENS = ("blue", "green")
#: Default opening of the subject, pixels (an elliptical kernel of this diameter; 0 or 1: off).
OPEN_PX = 3
#: Default smallest subject region kept, as a fraction of the frame's area.
MIN_AREA = 1e-3


def _check(rgb) -> np.ndarray:
    a = np.asarray(rgb, dtype=np.float32)
    if a.ndim != 3 or a.shape[2] != 3:
        raise InputError(f"expected an RGB frame (H, W, 3), got shape {a.shape}")
    return a


def screen_difference(rgb: np.ndarray, screen: str = "blue") -> np.ndarray:
    """The colour difference ``(H, W)`` float32: screen channel minus the larger other one, clipped to 0..1."""
    if screen not in SCREENS:
        raise InputError(f"--key: got {screen!r}, expected one of {SCREENS}")
    a = _check(rgb)
    k = 2 if screen == "blue" else 1
    others = [c for c in range(3) if c != k]
    d = a[..., k] - np.maximum(a[..., others[0]], a[..., others[1]])
    return np.clip(d, 0.0, 1.0)


def key_threshold(frames, screen: str = "blue") -> float:
    """Otsu's threshold (0..1) on the colour difference of ``frames`` (RGB 0..1) taken together."""
    diffs = [screen_difference(f, screen) for f in frames]
    if not diffs:
        raise InputError("key_threshold: no frames")
    q = np.round(np.concatenate([d.reshape(-1) for d in diffs]) * 255.0).astype(np.uint8)
    t, _ = cv2.threshold(q.reshape(1, -1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return float(t) / 255.0


def clean_subject(fg: np.ndarray, *, open_px: int = OPEN_PX, min_area: float = MIN_AREA) -> np.ndarray:
    """Open a bool subject mask and drop regions smaller than ``min_area`` of the frame (bool ``(H, W)``)."""
    m = np.asarray(fg, bool).astype(np.uint8)
    if open_px > 1:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (int(open_px), int(open_px)))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= float(min_area) * m.size
    return keep[lab]


def screen_key(
    rgb: np.ndarray,
    screen: str = "blue",
    *,
    threshold: float | None = None,
    open_px: int = OPEN_PX,
    min_area: float = MIN_AREA,
) -> np.ndarray:
    """The subject's matte of one frame shot on a blue or green screen.

    Parameters
    ----------
    rgb : ndarray (H, W, 3) float
        The frame, RGB 0..1.
    screen : {"blue", "green"}
    threshold : float, optional
        Colour difference (0..1) above which a pixel is screen; default Otsu's
        on this frame alone (give :func:`key_threshold` of several frames for a shot).
    open_px : int
        Opening of the subject, pixels (0 or 1: off).
    min_area : float
        Smallest subject region kept, fraction of the frame's area.

    Returns
    -------
    ndarray (H, W) float32
        1 on the subject, 0 on the screen.
    """
    d = screen_difference(rgb, screen)
    t = key_threshold([rgb], screen) if threshold is None else float(threshold)
    if not (np.isfinite(t) and 0.0 <= t <= 1.0):
        raise InputError(f"--threshold: got {threshold!r}, expected 0..1")
    return clean_subject(d <= t, open_px=open_px, min_area=min_area).astype(np.float32)
