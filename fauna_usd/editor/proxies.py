"""Reduced plate images for the page, cached on disk in ``SHOT/.fauna_editor/proxies/``.

A proxy is the plate at one frame as JPEG, at most :data:`MAX_WIDTH` pixels wide
(aspect kept; the page draws it stretched over the plate's full pixel size, so
every coordinate stays in plate pixels). The cache file's name carries the
source file's modification time and size, so a re-ingested plate makes a new one.
"""
from __future__ import annotations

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


def proxy_jpeg(shot, frame: int, *, max_width: int = MAX_WIDTH) -> bytes:
    """JPEG bytes of the proxy of ``shot``'s plate at ``frame``, from the cache when fresh.

    The plate file is the one the stage names at ``frame`` (never a path from a
    request) and must lie inside the shot folder.

    Raises
    ------
    InputError
        Frame outside the shot, or its plate file outside the shot folder.
    """
    import cv2

    f = shot.check_frame(frame)
    src = shot.frame_path(f)
    if not inside(src, shot.dir):
        raise InputError(f"frame {f}: its plate {src} lies outside the shot folder {shot.dir}; "
                         "the editor serves files of the shot only")
    st = src.stat()
    cache = Path(shot.dir) / CACHE_DIR / "proxies"
    out = cache / f"f{f:06d}.{st.st_mtime_ns}.{st.st_size}.w{max_width}.jpg"
    if out.is_file():
        return out.read_bytes()
    img = shot.read_frame(f)
    rgb = np.clip(np.asarray(img, np.float32) * 255 + 0.5, 0, 255).astype(np.uint8)
    w, h = proxy_size(rgb.shape[1], rgb.shape[0], max_width)
    if (w, h) != (rgb.shape[1], rgb.shape[0]):
        rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, QUALITY])
    if not ok:
        raise InputError(f"frame {f}: could not encode its proxy")
    data = buf.tobytes()
    cache.mkdir(parents=True, exist_ok=True)
    for old in cache.glob(f"f{f:06d}.*.w{max_width}.jpg"):
        old.unlink(missing_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(out)
    return data
