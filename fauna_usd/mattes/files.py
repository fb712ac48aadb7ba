"""Matte files: finding a matte sequence for a plate's frames, reading and writing one matte.

A matte sequence is given like a plate (``roto/m.####.png``, ``m.%04d.exr``
or a folder of numbered frames, :func:`fauna_usd.ingest.find_plates`) and
numbered like the plate's frames (a video plate's frames start at 1). Every
frame of the shot must have its matte, of the plate's size.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import PlateError

#: Values above this (0..1) count as subject where a hard mask is needed.
SUBJECT_LEVEL = 0.5


def read_matte(path: str | Path) -> np.ndarray:
    """Read one matte file as float32 ``(H, W)`` in 0..1 (1: subject).

    The matte is the file's alpha channel when it has one (2 or 4 channels),
    else its first channel (a grey or RGB matte is grey). Integer files are
    scaled to 0..1 by OpenImageIO; float files are clipped to 0..1.

    Raises
    ------
    PlateError
        When the file is missing, unreadable, truncated or holds NaN.
    """
    from ..images import read_pixels

    def channels(spec):
        ch = spec.alpha_channel if spec.alpha_channel >= 0 else (1 if spec.nchannels == 2 else 0)
        return ch, ch + 1, "float"

    pixels, spec = read_pixels(path, channels, ("matte file", "matte image", "matte"))
    m = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width)
    if not np.all(np.isfinite(m)):
        raise PlateError(f"{path}: the matte holds NaN or infinite values")
    return np.clip(m, 0.0, 1.0)


def write_matte(path: str | Path, matte: np.ndarray) -> None:
    """Write ``matte`` (``(H, W)`` bool or float 0..1) as a one-channel image (8-bit for PNG)."""
    from ..images import write_image

    m = np.asarray(matte)
    if m.ndim != 2:
        raise PlateError(f"{path}: a matte must be one channel (H, W), got shape {m.shape}")
    write_image(path, np.clip(m.astype(np.float32), 0.0, 1.0))


def find_mattes(
    pattern: str | Path, frames: range, size: tuple[int, int], *, exact: bool = False
) -> list[Path]:
    """The matte file of every frame in ``frames``, checked against the plate.

    Parameters
    ----------
    pattern : str or Path
        ``roto/m.####.png``, ``m.%04d.exr`` or a folder of numbered frames.
    frames : range
        The shot's frames (plate numbering), inclusive ``frames.start`` ..
        ``frames.stop - 1``.
    size : (int, int)
        The plate's width and height, pixels.
    exact : bool
        The sequence must hold exactly ``frames`` (ingest of a whole plate:
        the frame counts must match); otherwise frames outside are ignored.

    Returns
    -------
    list of Path
        ``files[k]`` is the matte of frame ``frames[k]``.

    Raises
    ------
    PlateError
        Naming the pattern and the first frame without a matte, or the file
        and frame of a matte that is unreadable or not the plate's size.
    """
    from ..images import VIDEO_SUFFIXES
    from ..ingest import find_plates

    if Path(str(pattern)).suffix.lower() in VIDEO_SUFFIXES:
        raise PlateError(f"--mattes {pattern}: expected an image sequence, not a video")
    try:
        seq = find_plates(pattern)
    except PlateError as exc:
        raise PlateError(f"--mattes: {exc}") from None
    have = range(seq.first, seq.first + len(seq.files))
    absent = [f for f in frames if f not in have]
    if absent:
        raise PlateError(
            f"--mattes {pattern}: no matte for frame {absent[0]} ({len(absent)} of the shot's "
            f"{len(frames)} frames {frames.start}..{frames.stop - 1} missing; the mattes have "
            f"frames {have.start}..{have.stop - 1})"
        )
    if exact and len(have) != len(frames):
        raise PlateError(
            f"--mattes {pattern}: {len(have)} mattes (frames {have.start}..{have.stop - 1}) for "
            f"{len(frames)} plate frames ({frames.start}..{frames.stop - 1}); give the same frames"
        )
    out = []
    for f in frames:
        path = seq.files[f - seq.first]
        m = read_matte(path)  # PlateError naming the file
        if (m.shape[1], m.shape[0]) != tuple(size):
            raise PlateError(
                f"{path}: the matte of frame {f} is {m.shape[1]}x{m.shape[0]}, expected "
                f"{size[0]}x{size[1]} like the plate"
            )
        out.append(path)
    return out
