"""Occlusion of contour anchors by the creature's own anatomy (paper section 3.6).

Contour anchor points have a world Z given by their anchor segment; they
become hidden when another part of the anatomy lies in front of them. Two
methods answer the same question, the same way
(:mod:`fauna_usd.occlusion.rule`):

* :class:`VisibilityRenderer` (:mod:`~fauna_usd.occlusion.renderer`) renders the
  ellipsoid anatomy with pyrender, offscreen through EGL, as a segment-ID
  image (``RenderFlags.SEG``: exact colours, no blending, no multisampling)
  plus its depth, seen by an orthographic camera that matches the plate
  pixel for pixel.
* :func:`analytic_visibility` (:mod:`~fauna_usd.occlusion.analytic`) intersects
  the view ray with every ellipsoid in numpy (points x ellipsoids,
  vectorised). It cross-checks the render in the tests and is the fallback
  when no GL context can be made (:func:`make_visibility` then warns once,
  saying why).

Definition
----------
An anchor at world point ``A`` on segment ``s`` (or on the world segment,
index ``-1``, paper section 3.6 "camera motion") is **hidden** iff the surface
nearest the viewer (largest world Z; the camera looks down -Z) along the view
ray through A's XY

1. exists (the ray hits the anatomy at all),
2. belongs to a segment other than ``s`` (with ``adjacent_occlude=False``:
   other than ``s``, its parent and its children), and
3. lies in front of ``A`` (its Z > ``A``'s Z).

``adjacent_occlude=True`` (the plain rule, the default of the functions here)
lets a segment's parent and children hide its anchors; ``False`` (what the
tracker uses, :class:`fauna_usd.track.TrackOptions` ``adjacent_occlusion``)
lets only non-adjacent segments hide an anchor, so anchors on an outline near
a joint, inside the neighbour's overlapping ellipsoid, stay visible; a parent
that really hides its child is then not seen.

Pixel sampling: ``A`` is turned into the pixel that contains it,
``floor(ImagePlane.world_to_pixels(A))``; the render reads that pixel and the
analytic method shoots its ray through the centre of that same pixel. Anchors
whose pixel lies outside the plate count as visible. World-segment anchors are
therefore hidden only when the creature is in front of them. An anchor inside
its own ellipsoid (e.g. on the segment axis) is hidden wherever a
neighbouring segment's ellipsoid overlaps in front of it (near joints);
anchors on their own segment's front surface are not.

Coordinates: world X right, Y up, Z toward the viewer (plate normal); pixels
x right, y down, origin at the top-left corner of the top-left pixel; image
arrays are indexed ``[row (y), column (x)]``. Segment-ID images
(:meth:`VisibilityRenderer.segment_image`, :func:`analytic_segment_image`)
hold the segment index of the front surface per pixel and ``-1`` where no
ellipsoid is hit (the world).

pyrender is imported only when a renderer is made; if ``PYOPENGL_PLATFORM`` is
unset then, it is set to ``egl`` (any other value makes :func:`make_visibility`
fall back, with its warning).
"""

from __future__ import annotations

import warnings

from ..errors import InputError
from ..kinematics import Model
from ..projection import ImagePlane
from .analytic import (
    AnalyticVisibility,
    analytic_segment_image,
    analytic_surface_image,
    analytic_visibility,
    front_surface,
)
from .renderer import VisibilityRenderer
from .rule import anchor_pixels, hidden_mask

__all__ = [
    "OcclusionFallbackWarning",
    "anchor_pixels",
    "front_surface",
    "hidden_mask",
    "analytic_visibility",
    "analytic_surface_image",
    "analytic_segment_image",
    "AnalyticVisibility",
    "VisibilityRenderer",
    "make_visibility",
    "EGL_PACKAGES",
]

#: Debian packages that provide EGL offscreen rendering on Mesa (llvmpipe).
EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libopengl0"

#: Methods :func:`make_visibility` accepts for ``prefer``.
METHODS = ("egl", "analytic")


class OcclusionFallbackWarning(UserWarning):
    """No GL context could be made; visibility falls back to the analytic method."""


def make_visibility(model: Model, plane: ImagePlane, *, prefer: str = "egl", **options):
    """The visibility method for a track: the renderer, or the analytic fallback.

    Parameters
    ----------
    model : Model
    plane : ImagePlane
    prefer : {"egl", "analytic"}, optional
        "egl" (default) tries :class:`VisibilityRenderer`; when no GL context
        can be made it warns once (:class:`OcclusionFallbackWarning`, one line
        saying why and how to get EGL) and returns :class:`AnalyticVisibility`.
        "analytic" returns :class:`AnalyticVisibility` without trying GL.
    **options
        Keyword options of :class:`VisibilityRenderer` (``subdivisions``,
        ``max_error_pixels``, ``adjacent_occlude``; the analytic fallback
        keeps ``adjacent_occlude``).

    Returns
    -------
    VisibilityRenderer or AnalyticVisibility
        Both offer ``visibility``, ``surface_image``, ``segment_image``,
        ``close`` and the context-manager protocol; ``.method`` says which.
    """
    if prefer not in METHODS:
        raise InputError(f"prefer must be one of {', '.join(METHODS)}, got {prefer!r}")
    if prefer == "egl":
        try:
            return VisibilityRenderer(model, plane, **options)
        except InputError:
            raise
        except Exception as exc:  # any failure to make the GL context: fall back
            why = " ".join(f"{type(exc).__name__}: {exc}".split())
            warnings.warn(
                f"occlusion: no EGL/OpenGL context ({why}); using the analytic "
                f"ray/ellipsoid visibility instead. For rendered visibility install "
                f"{EGL_PACKAGES} (apt-get install) and set PYOPENGL_PLATFORM=egl.",
                OcclusionFallbackWarning,
                stacklevel=2,
            )
    return AnalyticVisibility(model, plane, adjacent_occlude=options.get("adjacent_occlude", True))
