"""Reduced plate images for the page, cached on disk in ``SHOT/.fauna_editor/proxies/``.

A proxy is the plate at one frame as JPEG, at most :data:`MAX_WIDTH` pixels wide
(aspect kept; the page draws it stretched over the plate's full pixel size, so
every coordinate stays in plate pixels). The cache file's name carries the
source file's modification time and size, so a re-ingested plate makes a new one.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np

from ..errors import InputError

#: Widest proxy, pixels: a 1920x1080 plate becomes 960x540.
MAX_WIDTH = 960
#: JPEG quality of the proxies.
QUALITY = 88
#: The editor's hidden folder in the shot.
CACHE_DIR = ".fauna_editor"


def proxy_size(width: int, height: int, max_width: int = MAX_WIDTH) -> tuple[int, int]:
    """Size of the proxy of a ``width`` x ``height`` plate."""
    if width <= max_width:
        return int(width), int(height)
    return int(max_width), max(1, int(round(height * max_width / width)))


def inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` (resolved, symlinks followed) lies inside ``folder``."""
    try:
        Path(path).resolve().relative_to(Path(folder).resolve())
    except ValueError:
        return False
    return True


def plate_source(shot, frame: int) -> Path:
    """The plate file of ``shot`` at ``frame`` (the one the stage names, never a path from a
    request); InputError when the frame is outside the shot or the file outside the shot folder."""
    f = shot.check_frame(frame)
    src = shot.frame_path(f)
    if not inside(src, shot.dir):
        raise InputError(
            f"frame {f}: its plate {src} lies outside the shot folder {shot.dir}; "
            "the editor serves files of the shot only"
        )
    return src


def cached_proxy(shot_dir: Path, frame: int, src: Path, *, max_width: int = MAX_WIDTH) -> Path:
    """Path of the cache file for ``src`` (it may not exist yet)."""
    st = Path(src).stat()
    return (
        Path(shot_dir)
        / CACHE_DIR
        / "proxies"
        / f"f{int(frame):06d}.{st.st_mtime_ns}.{st.st_size}.w{max_width}.jpg"
    )


def make_proxy(
    frame: int, src: Path, out: Path, read_frame, *, plate_width: int, max_width: int = MAX_WIDTH
) -> bytes:
    """Decode ``src``, reduce it, encode JPEG, write ``out`` atomically; returns the bytes.

    PNG and JPEG plates are decoded by OpenCV as 8-bit (JPEG at half size when the
    proxy is half the plate or less); other formats through ``read_frame(frame)``
    (float RGB 0..1, e.g. :meth:`fauna_usd.stage.shot.Shot.read_frame`).
    """
    import cv2

    bgr = None
    suffix = Path(src).suffix.lower()
    if suffix in (".png", ".jpg", ".jpeg"):
        half = suffix != ".png" and plate_width >= 2 * max_width
        bgr = cv2.imread(str(src), cv2.IMREAD_REDUCED_COLOR_2 if half else cv2.IMREAD_COLOR)
    if bgr is None:
        img = read_frame(frame)
        rgb = np.clip(np.asarray(img, np.float32) * 255 + 0.5, 0, 255).astype(np.uint8)
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    w, h = proxy_size(plate_width, round(bgr.shape[0] * plate_width / bgr.shape[1]), max_width)
    if (w, h) != (bgr.shape[1], bgr.shape[0]):
        bgr = cv2.resize(bgr, (w, h), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, QUALITY])
    if not ok:
        raise InputError(f"frame {frame}: could not encode its proxy")
    data = buf.tobytes()
    out.parent.mkdir(parents=True, exist_ok=True)
    for old in out.parent.glob(f"f{int(frame):06d}.*.w{max_width}.jpg"):
        if old != out:
            old.unlink(missing_ok=True)
    tmp = out.with_name(f"{out.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    tmp.write_bytes(data)
    tmp.replace(out)
    return data


def proxy_jpeg(shot, frame: int, *, max_width: int = MAX_WIDTH) -> bytes:
    """JPEG bytes of the proxy of ``shot``'s plate at ``frame``, from the cache when fresh.

    Raises
    ------
    InputError
        Frame outside the shot, or its plate file outside the shot folder.
    """
    src = plate_source(shot, frame)
    out = cached_proxy(shot.dir, frame, src, max_width=max_width)
    if out.is_file():
        return out.read_bytes()
    return make_proxy(frame, src, out, shot.read_frame, plate_width=shot.plane.width, max_width=max_width)
