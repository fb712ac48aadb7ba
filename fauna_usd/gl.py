"""Offscreen GL for every pyrender user in fauna_usd (EGL, Mesa llvmpipe).

Two facts of pyrender 0.1.45 live here so no caller trips on them:
``PYOPENGL_PLATFORM`` must be ``egl`` before PyOpenGL is imported, and
``np.infty`` (gone in numpy 2) must exist. And
``OffscreenRenderer.delete`` calls ``eglTerminate`` on the display that
every EGL context of the process shares, breaking every other live
renderer: :func:`close_offscreen` destroys only its own context while
other renderers are open.
"""

from __future__ import annotations

import os
import sys

import numpy as np

#: ids of the owners of open offscreen renderers (they share one EGL display).
OPEN_RENDERERS: set = set()


def import_pyrender():
    """Import pyrender for offscreen EGL rendering (sets PYOPENGL_PLATFORM=egl).

    Raises
    ------
    RuntimeError
        When PyOpenGL was already imported for another platform.
    """
    platform = os.environ.get("PYOPENGL_PLATFORM")
    if platform is None:
        if "OpenGL" in sys.modules:
            raise RuntimeError(
                "PyOpenGL was imported before fauna_usd set "
                "PYOPENGL_PLATFORM=egl, so EGL can no longer be selected"
            )
        os.environ["PYOPENGL_PLATFORM"] = platform = "egl"
    if platform != "egl":
        raise RuntimeError(f"PYOPENGL_PLATFORM is {platform!r}, not 'egl'")
    if not hasattr(np, "infty"):  # pyrender 0.1.45 still uses the numpy 1 name
        np.infty = np.inf
    import pyrender

    return pyrender


def open_offscreen(owner, width: int, height: int):
    """A pyrender OffscreenRenderer registered to ``owner``."""
    pyrender = import_pyrender()
    gl = pyrender.OffscreenRenderer(width, height)
    OPEN_RENDERERS.add(id(owner))
    return gl


def close_offscreen(owner, gl) -> None:
    """Free ``gl`` (owned by ``owner``) without breaking the other live renderers."""
    if gl is None:
        return
    OPEN_RENDERERS.discard(id(owner))
    platform = gl._platform
    try:
        platform.make_current()
        gl._renderer.delete()
    finally:
        if OPEN_RENDERERS:
            from OpenGL.EGL import eglDestroyContext

            eglDestroyContext(platform._egl_display, platform._egl_context)
            platform._egl_context = platform._egl_display = None
        else:
            platform.delete_context()
        gl._renderer = gl._platform = None  # its __del__ then has nothing to free
