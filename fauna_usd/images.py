"""Reading and writing frames: image files through OpenImageIO, video through OpenCV.

Images are float32 arrays ``(H, W, 3)``, RGB, 0..1, rows top to bottom
(image y down). Video files are decoded with OpenCV (FFmpeg backend);
OpenImageIO reads and writes every still format (PNG, EXR, JPEG, TIFF ...).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import PlateError

#: File suffixes treated as video containers (decoded with OpenCV).
VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg")
#: JPEG quality (0..100) of frames written as .jpg.
JPEG_QUALITY = 92
#: File suffixes treated as still frames (read with OpenImageIO).
IMAGE_SUFFIXES = (".png", ".exr", ".jpg", ".jpeg", ".tif", ".tiff", ".dpx", ".tga", ".bmp", ".hdr")


def read_image(path: str | Path) -> np.ndarray:
    """Read a still frame as float32 RGB ``(H, W, 3)`` in 0..1.

    Greyscale frames are repeated to three channels; alpha is dropped.

    Raises
    ------
    PlateError
        When the file is missing, unreadable or truncated.
    """
    import OpenImageIO as oiio

    def channels(spec):
        # 8-bit files are read as bytes and scaled here: the same values as
        # OpenImageIO's float conversion (x * (1 / 255) in float32), at less cost.
        eight = spec.format == oiio.TypeDesc("uint8")
        return 0, min(spec.nchannels, 3), "uint8" if eight else "float"

    pixels, spec = read_pixels(path, channels, ("frame file", "image", "image"))
    if np.asarray(pixels).dtype == np.uint8:
        pixels = np.asarray(pixels, np.uint8).astype(np.float32) * np.float32(1.0 / 255.0)
    img = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, -1)
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    elif img.shape[2] == 2:
        img = np.repeat(img[:, :, :1], 3, axis=2)
    return img


def read_pixels(path: str | Path, channels, names: tuple[str, str, str]):
    """Open ``path`` with OpenImageIO and read the channels ``channels(spec)`` chooses.

    Parameters
    ----------
    path : str or Path
    channels : callable
        ``channels(spec) -> (first, end, format)``: the channel range and the
        OpenImageIO pixel type (``"float"``, ``"uint8"``) to read.
    names : (str, str, str)
        What the file is in the three errors: missing (``"frame file"``),
        unreadable (``"image"``), truncated (``"image"``).

    Returns
    -------
    pixels : ndarray
        As OpenImageIO returns them.
    spec : ImageSpec

    Raises
    ------
    PlateError
        When the file is missing, unreadable or truncated, naming it.
    """
    import OpenImageIO as oiio

    missing, unreadable, corrupt = names
    path = Path(path)
    if not path.is_file():
        raise PlateError(f"{path}: {missing} does not exist")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise PlateError(
            f"{path}: not a readable {unreadable} ({' '.join(oiio.geterror().split()) or 'unknown format'})"
        )
    try:
        spec = inp.spec()
        first, end, fmt = channels(spec)
        pixels = inp.read_image(0, 0, first, end, fmt)
        err = inp.geterror() if hasattr(inp, "geterror") else ""
    finally:
        inp.close()
    if pixels is None or (isinstance(pixels, np.ndarray) and pixels.size == 0) or err:
        detail = " ".join((err or "no pixels").split())
        raise PlateError(f"{path}: truncated or corrupt {corrupt} ({detail})")
    return pixels, spec


def write_image(path: str | Path, image: np.ndarray) -> None:
    """Write a float (0..1) or uint8 image ``(H, W[, C])`` with OpenImageIO.

    8-bit formats (PNG, JPEG) receive uint8, others float. The file is
    written to a temporary name beside it and renamed into place.
    """
    import os

    import OpenImageIO as oiio

    path = Path(path)
    img = np.asarray(image)
    if img.ndim == 2:
        img = img[:, :, None]
    eight_bit = path.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp", ".tga")
    if eight_bit and img.dtype != np.uint8:
        img = np.clip(np.rint(np.asarray(img, np.float32) * 255.0), 0, 255).astype(np.uint8)
    elif not eight_bit and img.dtype == np.uint8:
        img = img.astype(np.float32) / 255.0
    fmt = "uint8" if img.dtype == np.uint8 else "float"
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    out = oiio.ImageOutput.create(str(tmp))
    if out is None:
        raise PlateError(f"{path}: cannot write this format ({oiio.geterror().strip()})")
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], img.shape[2], fmt)
    if path.suffix.lower() in (".jpg", ".jpeg"):
        spec.attribute("Compression", f"jpeg:{JPEG_QUALITY}")
    if not out.open(str(tmp), spec) or not out.write_image(np.ascontiguousarray(img)):
        msg = out.geterror()
        out.close()
        raise PlateError(f"{path}: writing failed ({msg.strip()})")
    out.close()
    os.replace(tmp, path)


def iter_video(path: str | Path, *, start: int = 0, stop: int | None = None):
    """Yield the frames of a video file as float32 RGB ``(H, W, 3)`` in 0..1.

    ``start`` and ``stop`` are 0-based decode positions (``stop`` exclusive,
    None: to the end). Frames before ``start`` are only grabbed (demuxed and
    decoded, no colour conversion: OpenCV's seeking is not frame-accurate for
    every codec), and nothing after ``stop`` is read.

    Raises
    ------
    PlateError
        When OpenCV cannot open the file or it holds no frame.
    """
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise PlateError(f"{path}: OpenCV cannot open this video (unknown container or codec)")
    count = 0
    try:
        while count < start:
            if not cap.grab():
                break
            count += 1
        while stop is None or count < stop:
            ok, bgr = cap.read()
            if not ok:
                break
            count += 1
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0
    finally:
        cap.release()
    if count == 0:
        raise PlateError(f"{path}: the video holds no decodable frame")


def video_fps(path: str | Path) -> float:
    """Frame rate reported by the container, or 0.0 when unknown."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    fps = float(cap.get(cv2.CAP_PROP_FPS)) if cap.isOpened() else 0.0
    cap.release()
    return fps if np.isfinite(fps) else 0.0
