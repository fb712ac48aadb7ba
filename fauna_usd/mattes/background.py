"""Mattes from a background model of a locked-off camera, learned from the shot's own frames.

The background image comes from one of two models, then a pixel is
subject where its largest channel difference to it exceeds Otsu's threshold
(``cv2.THRESH_OTSU``) over the differences of up to ``samples`` frames
spread evenly over the shot:

* ``"median"`` (default): the per-pixel temporal median of those frames.
* ``"mog2"``: the background image (``getBackgroundImage``) of OpenCV's
  ``BackgroundSubtractorMOG2`` (history: the shot's length) after it has
  seen every frame once.

Both need the subject to move: a pixel it covers in most of the shot
becomes background. Measured on a generated locked-off clip
(tests/test_mattes.py) both find the subject (IoU 0.99); OpenCV's own
foreground masks of MOG2 and KNN, and KNN's background image, were tried
and found far worse there (IoU 0.1-0.6: a subject seen in a quarter of the
frames at a pixel becomes one of the background's modes), so they are not
offered.

Every matte is then cleaned like the keyer's
(:func:`fauna_usd.mattes.key.clean_subject`). The camera must not move:
a panning shot gives nonsense (use a roto or a keyer there).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import cv2
import numpy as np

from ..errors import InputError
from .key import MIN_AREA, OPEN_PX, clean_subject

METHODS = ("median", "mog2")
#: Default number of frames the median background is taken over.
SAMPLES = 25


def _u8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(np.asarray(rgb, np.float32) * 255.0), 0, 255).astype(np.uint8)


def _median_background(read, picks) -> np.ndarray:
    return np.median(np.stack([_u8(read(f)) for f in picks]), axis=0).astype(np.uint8)


def _mog2_background(read, frames) -> np.ndarray:
    sub = cv2.createBackgroundSubtractorMOG2(history=len(frames), detectShadows=True)
    for f in frames:
        sub.apply(cv2.cvtColor(_u8(read(f)), cv2.COLOR_RGB2BGR))
    return cv2.cvtColor(sub.getBackgroundImage(), cv2.COLOR_BGR2RGB)


def _difference_mattes(read, frames, bg, picks, open_px, min_area):
    bg = bg.astype(np.int16)

    def diff(f):
        return np.abs(_u8(read(f)).astype(np.int16) - bg).max(axis=2).astype(np.uint8)

    q = np.concatenate([diff(f).reshape(-1) for f in picks])
    t, _ = cv2.threshold(q.reshape(1, -1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    for f in frames:
        yield f, clean_subject(diff(f) > t, open_px=open_px, min_area=min_area).astype(np.float32)


def background_mattes(
    read: Callable[[int], np.ndarray],
    frames,
    *,
    method: str = "median",
    samples: int = SAMPLES,
    open_px: int = OPEN_PX,
    min_area: float = MIN_AREA,
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(frame, matte)`` for every frame of a locked-off shot.

    Parameters
    ----------
    read : callable
        ``read(frame)`` -> the frame, RGB float ``(H, W, 3)`` 0..1.
    frames : sequence of int
        The shot's frames (two or more).
    method : {"median", "mog2"}
    samples : int
        Frames (spread evenly) the median and the threshold are taken over.
    open_px, min_area
        Clean-up of each matte (:func:`fauna_usd.mattes.key.clean_subject`).

    Yields
    ------
    frame : int
    matte : ndarray (H, W) float32
        1 on the subject, 0 on the background.
    """
    frames = list(frames)
    if method not in METHODS:
        raise InputError(f"--method: got {method!r}, expected one of {METHODS}")
    if len(frames) < 2:
        raise InputError(f"a background model needs two frames or more, the shot has {len(frames)}")
    if int(samples) < 2:
        raise InputError(f"--samples: got {samples!r}, expected 2 or more frames")
    n = min(int(samples), len(frames))
    picks = sorted({frames[int(round(i))] for i in np.linspace(0, len(frames) - 1, n)})
    bg = _median_background(read, picks) if method == "median" else _mog2_background(read, frames)
    yield from _difference_mattes(read, frames, bg, picks, open_px, min_area)
