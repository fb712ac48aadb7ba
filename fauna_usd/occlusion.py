"""Occlusion of contour anchors by the creature's own anatomy (paper section 3.6).

Contour anchor points have a world Z given by their anchor segment; they
become hidden when another part of the anatomy lies in front of them. Two
methods answer the same question:

* :class:`VisibilityRenderer` renders the ellipsoid anatomy with pyrender,
  offscreen through EGL, as a segment-ID image (``RenderFlags.SEG``: exact
  colours, no blending, no multisampling) plus its depth, seen by an
  orthographic camera that matches the plate pixel for pixel.
* :func:`analytic_visibility` intersects the view ray with every ellipsoid in
  numpy (points x ellipsoids, vectorised). It cross-checks the render in the
  tests and is the fallback when no GL context can be made
  (:func:`make_visibility` then warns once, saying why).

Definition (both methods implement it identically)
--------------------------------------------------
An anchor at world point ``A`` on segment ``s`` (or on the world segment,
index ``-1``, paper section 3.6 "camera motion") is **hidden** iff the surface
nearest the viewer (largest world Z; the camera looks down -Z) along the view
ray through A's XY

1. exists (the ray hits the anatomy at all),
2. belongs to a segment other than ``s`` (with ``adjacent_occlude=False``:
   other than ``s``, its parent and its children), and
3. lies in front of ``A`` (its Z > ``A``'s Z).

Adjacent segments: the ellipsoids of a segment and of its parent overlap at
their joint by construction, so an anchor on a segment's outline near a
joint lies inside the neighbour's ellipsoid although the image shows that
outline (the union's edge is there). ``adjacent_occlude=True`` (the plain
rule, the default of the functions here) hides such anchors;
``False`` (what the tracker uses, :class:`fauna_usd.track.TrackOptions`
``adjacent_occlusion``) lets only non-adjacent segments hide an anchor. On the
samples the plain rule removes true contour information at every joint: the
dancer's mean joint error is 77 mm with it and 73 mm without, the quadruped's
110 and 108 mm (the default track of each sample with only the rule switched,
before the solver's acceleration); the cost is that a
parent which really hides its child (a forearm behind its own upper arm) is
not seen.

Pixel sampling: ``A`` is turned into the pixel that contains it,
``floor(ImagePlane.world_to_pixels(A))``; the render reads that pixel and the
analytic method shoots its ray through the centre of that same pixel, so both
answer the same question. Anchors whose pixel lies outside the plate count as
visible (nothing is known about what covers them; they keep pulling, as
before occlusion existed). World-segment anchors are therefore hidden only
when the creature is in front of them, never otherwise.

Coordinates: world X right, Y up, Z toward the viewer (plate normal); pixels
x right, y down, origin at the top-left corner of the top-left pixel; image
arrays are indexed ``[row (y), column (x)]``.

pyrender is imported only when a renderer is made; if ``PYOPENGL_PLATFORM`` is
unset then, it is set to ``egl`` (any other value makes :func:`make_visibility`
fall back, with its warning). Note for anchor placement: an anchor inside its
own ellipsoid (e.g. on the segment axis) is hidden wherever a neighbouring
segment's ellipsoid overlaps in front of it (near joints); anchors on their
own segment's front surface are not.

Segment-ID images (:meth:`VisibilityRenderer.segment_image`,
:func:`analytic_segment_image`) hold the segment index of the front surface
per pixel and ``-1`` where no ellipsoid is hit (the world).
"""
from __future__ import annotations

import warnings

import numpy as np

from .errors import FaunaError, InputError
from .kinematics import Model, ellipsoid_world
from .gl import close_offscreen, import_pyrender, open_offscreen
from .projection import ImagePlane

__all__ = [
    "OcclusionFallbackWarning", "anchor_pixels", "front_surface", "hidden_mask",
    "analytic_visibility", "analytic_surface_image", "analytic_segment_image",
    "AnalyticVisibility", "VisibilityRenderer", "make_visibility", "EGL_PACKAGES",
]

#: Debian packages that provide EGL offscreen rendering on Mesa (llvmpipe).
EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libopengl0"

#: Methods :func:`make_visibility` accepts for ``prefer``.
METHODS = ("egl", "analytic")


class OcclusionFallbackWarning(UserWarning):
    """No GL context could be made; visibility falls back to the analytic method."""


# --------------------------------------------------------------------------- validation


def _check_pose(model: Model, world_rot, world_pos) -> tuple[np.ndarray, np.ndarray]:
    n = len(model.hierarchy)
    wr = np.asarray(world_rot, dtype=float)
    wp = np.asarray(world_pos, dtype=float)
    if wr.shape != (n, 3, 3) or wp.shape != (n, 3):
        raise InputError(f"model {model.name!r} has {n} segments: expected world_rot ({n}, 3, 3) "
                         f"and world_pos ({n}, 3), got {wr.shape} and {wp.shape}")
    if not (np.all(np.isfinite(wr)) and np.all(np.isfinite(wp))):
        raise InputError(f"the pose of model {model.name!r} holds NaN or infinite values")
    return wr, wp


def _check_anchors(model: Model, anchor_segments, anchor_world) -> tuple[np.ndarray, np.ndarray]:
    seg = np.asarray(anchor_segments)
    pts = np.asarray(anchor_world, dtype=float)
    if seg.ndim != 1 or pts.shape != (len(seg), 3):
        raise InputError(f"expected anchor_segments (P,) and anchor_world (P, 3), "
                         f"got {seg.shape} and {pts.shape}")
    if seg.size and not np.issubdtype(seg.dtype, np.integer):
        raise InputError(f"anchor_segments must be integer segment indices, got dtype {seg.dtype}")
    seg = seg.astype(int)
    n = len(model.hierarchy)
    bad = (seg < -1) | (seg >= n)
    if np.any(bad):
        raise InputError(f"anchor segment {int(seg[bad][0])} is out of range: model "
                         f"{model.name!r} has segments 0..{n - 1}, and -1 is the world")
    if not np.all(np.isfinite(pts)):
        raise InputError("anchor_world holds NaN or infinite positions")
    return seg, pts


# --------------------------------------------------------------------------- shared core


def anchor_pixels(plane: ImagePlane, anchor_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plate pixel containing each anchor.

    Parameters
    ----------
    plane : ImagePlane
    anchor_world : ndarray, shape (P, 3)
        World positions, world units (Z ignored).

    Returns
    -------
    pixels : ndarray of int, shape (P, 2)
        ``floor(plane.world_to_pixels(A))`` as (column x, row y); meaningful
        only where ``inside``.
    inside : ndarray of bool, shape (P,)
        Whether that pixel lies on the plate (``0 <= x < width``,
        ``0 <= y < height``).
    """
    px = np.floor(plane.world_to_pixels(np.asarray(anchor_world, dtype=float).reshape(-1, 3)))
    inside = ((px[:, 0] >= 0) & (px[:, 0] < plane.width)
              & (px[:, 1] >= 0) & (px[:, 1] < plane.height))
    pixels = np.where(inside[:, None], px, 0).astype(int)
    return pixels, inside


def front_surface(model: Model, world_rot: np.ndarray, world_pos: np.ndarray,
                  xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Front surface of the anatomy along view rays, by ray/ellipsoid intersection.

    The ray through world ``(x, y)`` runs along Z; with ``M = axes @ diag(radii)``
    mapping the unit sphere to an ellipsoid centred at ``c``, the ray point
    ``p(z) = (x, y, z)`` lies on the surface when
    ``|M^-1 (q - c) + z M^-1 e_z| = 1`` with ``q = (x, y, 0)``: a quadratic in
    ``z`` whose larger root is the surface facing the viewer. Vectorised over
    rays x ellipsoids.

    Parameters
    ----------
    model : Model
    world_rot, world_pos : ndarray, shapes (N, 3, 3) and (N, 3)
        Segment frames in world (:func:`fauna_usd.kinematics.forward_kinematics`).
    xy : ndarray, shape (..., 2)
        Ray positions in world X, Y, world units.

    Returns
    -------
    segment : ndarray of int, shape (...)
        Segment of the front surface, -1 where the ray hits nothing.
    z : ndarray, shape (...)
        World Z of the front surface, ``-inf`` where the ray hits nothing.
    """
    xy = np.asarray(xy, dtype=float)
    shape = xy.shape[:-1]
    q = xy.reshape(-1, 2)
    centers, axes = ellipsoid_world(model, world_rot, world_pos)
    # B = diag(1/r) @ axes^T maps world offsets into the unit-sphere frame.
    b = np.swapaxes(axes, -1, -2) / model.anatomy.radii[:, :, None]          # (E, 3, 3)
    v = b[:, :, 2]                                                           # (E, 3)
    u0 = (np.einsum("eij,pj->pei", b[:, :, :2], q)
          - np.einsum("eij,ej->ei", b, centers)[None])                      # (P, E, 3)
    a = np.einsum("ei,ei->e", v, v)[None]                                   # (1, E)
    half_b = np.einsum("pei,ei->pe", u0, v)
    c = np.einsum("pei,pei->pe", u0, u0) - 1.0
    disc = half_b * half_b - a * c
    hit = disc >= 0.0
    zs = np.where(hit, (-half_b + np.sqrt(np.where(hit, disc, 0.0))) / a, -np.inf)
    if zs.shape[1] == 0:
        return np.full(shape, -1, dtype=int), np.full(shape, -np.inf)
    k = np.argmax(zs, axis=1)
    z = np.take_along_axis(zs, k[:, None], axis=1)[:, 0]
    seg = np.where(np.isfinite(z), model.anatomy.segments[k], -1)
    return seg.reshape(shape), z.reshape(shape)


def hidden_mask(front_segment: np.ndarray, front_z: np.ndarray, anchor_segments: np.ndarray,
                anchor_z: np.ndarray, *, parents: np.ndarray | None = None) -> np.ndarray:
    """The hidden-anchor rule of this module, from the front surface at each anchor.

    Hidden iff a surface exists (``front_segment >= 0``), it belongs to another
    segment than the anchor's, and it lies in front (``front_z > anchor_z``).
    With ``parents`` (the hierarchy's parent index per segment, -1 for the
    root), the anchor segment's parent and children do not hide it either
    (``adjacent_occlude=False`` in the module notes).
    """
    front_segment = np.asarray(front_segment)
    anchor_segments = np.asarray(anchor_segments)
    hidden = ((front_segment >= 0) & (front_segment != anchor_segments)
              & (front_z > anchor_z))
    if parents is not None:
        parents = np.asarray(parents)
        body = (front_segment >= 0) & (anchor_segments >= 0)
        fs = np.where(body, front_segment, 0)
        sa = np.where(body, anchor_segments, 0)
        adjacent = body & ((parents[sa] == fs) | (parents[fs] == sa))
        hidden &= ~adjacent
    return hidden


def _pixel_centres(plane: ImagePlane, pixels: np.ndarray) -> np.ndarray:
    return plane.pixels_to_world(pixels + 0.5)[..., :2]


def analytic_visibility(model: Model, world_rot: np.ndarray, world_pos: np.ndarray,
                        plane: ImagePlane, anchor_segments: np.ndarray,
                        anchor_world: np.ndarray, *, adjacent_occlude: bool = True) -> np.ndarray:
    """Visibility of anchors by ray/ellipsoid intersection (section 3.6), numpy only.

    Implements the module's definition: the ray runs through the centre of
    the plate pixel containing each anchor.

    Parameters
    ----------
    model : Model
    world_rot, world_pos : ndarray, shapes (N, 3, 3) and (N, 3)
        The frame's (predicted) pose as segment frames in world.
    plane : ImagePlane
    anchor_segments : ndarray of int, shape (P,)
        Anchor segment per point, -1 for the world segment.
    anchor_world : ndarray, shape (P, 3)
        Anchor positions in world, world units.
    adjacent_occlude : bool, keyword-only
        Whether a segment's parent and children may hide its anchors (module
        notes; default True, the plain rule).

    Returns
    -------
    ndarray of bool, shape (P,)
        True where visible (outside the plate counts as visible).
    """
    wr, wp = _check_pose(model, world_rot, world_pos)
    seg, pts = _check_anchors(model, anchor_segments, anchor_world)
    pixels, inside = anchor_pixels(plane, pts)
    visible = np.ones(len(seg), dtype=bool)
    if np.any(inside):
        fs, fz = front_surface(model, wr, wp, _pixel_centres(plane, pixels[inside]))
        parents = None if adjacent_occlude else model.hierarchy.parents
        visible[inside] = ~hidden_mask(fs, fz, seg[inside], pts[inside, 2], parents=parents)
    return visible


def analytic_surface_image(model: Model, world_rot: np.ndarray, world_pos: np.ndarray,
                           plane: ImagePlane, *, rows_per_chunk: int = 64
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Segment-ID and front-Z images of the anatomy, rays through pixel centres.

    Parameters
    ----------
    rows_per_chunk : int, optional
        Plate rows intersected at once (bounds memory to about
        ``rows_per_chunk * width * E * 80`` bytes). Default 64.

    Returns
    -------
    segments : ndarray of int32, shape (H, W)
        Front segment per pixel, -1 for none.
    z : ndarray, shape (H, W)
        World Z of the front surface, ``-inf`` for none.
    """
    wr, wp = _check_pose(model, world_rot, world_pos)
    if rows_per_chunk < 1:
        raise InputError(f"rows_per_chunk must be at least 1, got {rows_per_chunk}")
    h, w = plane.height, plane.width
    seg = np.empty((h, w), dtype=np.int32)
    z = np.empty((h, w))
    cols = np.arange(w)
    for r0 in range(0, h, rows_per_chunk):
        rows = np.arange(r0, min(h, r0 + rows_per_chunk))
        pix = np.stack(np.meshgrid(cols, rows), axis=-1)
        seg[rows], z[rows] = front_surface(model, wr, wp, _pixel_centres(plane, pix))
    return seg, z


def analytic_segment_image(model: Model, world_rot: np.ndarray, world_pos: np.ndarray,
                           plane: ImagePlane) -> np.ndarray:
    """Segment-ID image ``(H, W)`` int32 (-1: no anatomy), analytic method."""
    return analytic_surface_image(model, world_rot, world_pos, plane)[0]


class _VisibilityBase:
    """Interface shared by the renderer and its analytic stand-in."""

    method = ""

    def __init__(self, model: Model, plane: ImagePlane, *, adjacent_occlude: bool = True):
        if not isinstance(model, Model):
            raise InputError(f"expected a fauna_usd Model, got {type(model).__name__}")
        if not isinstance(plane, ImagePlane):
            raise InputError(f"expected an ImagePlane, got {type(plane).__name__}")
        self.model = model
        self.plane = plane
        #: Whether a segment's parent and children may hide its anchors (module notes).
        self.adjacent_occlude = bool(adjacent_occlude)
        self._closed = False

    @property
    def _parents(self):
        """``parents`` argument of :func:`hidden_mask` for this visibility."""
        return None if self.adjacent_occlude else self.model.hierarchy.parents

    def _check_open(self):
        if self._closed:
            raise FaunaError(f"the {self.method} visibility of model {self.model.name!r} "
                             "was closed; make a new one")

    def close(self) -> None:
        """Release resources (idempotent)."""
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def segment_image(self, world_rot: np.ndarray, world_pos: np.ndarray) -> np.ndarray:
        """Segment-ID image ``(H, W)`` int32 of the anatomy at a pose (-1: no anatomy)."""
        return self.surface_image(world_rot, world_pos)[0]


class AnalyticVisibility(_VisibilityBase):
    """The analytic method behind the renderer's interface (no GL needed).

    Parameters
    ----------
    model : Model
    plane : ImagePlane
    adjacent_occlude : bool, optional
        See :class:`VisibilityRenderer`.
    """

    method = "analytic"

    def visibility(self, world_rot, world_pos, anchor_segments, anchor_world) -> np.ndarray:
        """See :func:`analytic_visibility`."""
        self._check_open()
        return analytic_visibility(self.model, world_rot, world_pos, self.plane,
                                   anchor_segments, anchor_world,
                                   adjacent_occlude=self.adjacent_occlude)

    def surface_image(self, world_rot, world_pos) -> tuple[np.ndarray, np.ndarray]:
        """See :func:`analytic_surface_image`."""
        self._check_open()
        return analytic_surface_image(self.model, world_rot, world_pos, self.plane)


# --------------------------------------------------------------------------- rendering


def _segment_colour(segment: int) -> tuple[int, int, int]:
    """RGB ID colour of a segment: ``segment + 1`` in base 256 (never black)."""
    i = int(segment) + 1
    return (i & 255, (i >> 8) & 255, (i >> 16) & 255)


def _decode_colours(rgb: np.ndarray) -> np.ndarray:
    """Segment index per pixel from ID colours ``(..., 3 or 4)`` uint8 (black, the
    background, is -1)."""
    rgb = np.asarray(rgb)
    if rgb.shape[-1] == 4 and rgb.dtype == np.uint8 and rgb.flags.c_contiguous:
        packed = rgb.view("<u4")[..., 0] & np.uint32(0xFFFFFF)    # alpha dropped
        return packed.astype(np.int32) - 1
    rgb = rgb[..., :3].astype(np.int32)
    return rgb[..., 0] + (rgb[..., 1] << 8) + (rgb[..., 2] << 16) - 1


def _unit_sphere_error(subdivisions: int) -> float:
    """Worst radial error of the balanced icosphere of :func:`_sphere_mesh`, unit radius."""
    import trimesh
    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    d_min = float(np.min(np.einsum("fi,fi->f", ico.face_normals, ico.triangles_center)))
    return (1.0 - d_min) / (1.0 + d_min)


def _sphere_mesh(pyrender, subdivisions: int):
    """A unit icosphere scaled so its vertices (outside) and facet centres
    (inside) straddle the unit sphere with equal error."""
    import trimesh
    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    d_min = float(np.min(np.einsum("fi,fi->f", ico.face_normals, ico.triangles_center)))
    ico.apply_scale(2.0 / (1.0 + d_min))
    return pyrender.Mesh.from_trimesh(ico, smooth=True)


def _id_renderer_class(pyrender):
    """pyrender's Renderer with a single-sample framebuffer and a raw readback.

    pyrender 0.1.45 renders offscreen into a 4x multisampled framebuffer (even
    for SEG renders, which disable multisampling but still pay for 4 samples
    on llvmpipe) and converts depth with the perspective formula, which is
    wrong for orthographic cameras. This subclass renders into one sample per
    pixel and returns the raw RGBA bytes and window depth (0..1) of a
    requested rectangle; :class:`VisibilityRenderer` converts only what it
    needs. It relies on three private methods of pyrender 0.1.45 (pinned in
    pyproject.toml); the tests check the result against the analytic method.
    """
    from OpenGL import GL

    class _IdRenderer(pyrender.renderer.Renderer):
        read_rect = None        # (x, y, w, h) in GL window coordinates (origin bottom-left)

        def _configure_main_framebuffer(self):
            dims = (self.viewport_width, self.viewport_height)
            if self._main_fb is not None and self._main_fb_dims != dims:
                self._delete_main_framebuffer()
            if self._main_fb is None:
                self._main_cb, self._main_db = GL.glGenRenderbuffers(2)
                GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_cb)
                GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA, *dims)
                GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_db)
                GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, *dims)
                self._main_fb = GL.glGenFramebuffers(1)
                GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
                GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0,
                                             GL.GL_RENDERBUFFER, self._main_cb)
                GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT,
                                             GL.GL_RENDERBUFFER, self._main_db)
                self._main_fb_ms = self._main_fb      # the forward pass draws here
                self._main_fb_dims = dims

        def _delete_main_framebuffer(self):
            if self._main_fb is not None:
                GL.glDeleteFramebuffers(1, [self._main_fb])
                GL.glDeleteRenderbuffers(2, [self._main_cb, self._main_db])
            self._main_fb = self._main_fb_ms = self._main_cb = self._main_db = None
            self._main_cb_ms = self._main_db_ms = None
            self._main_fb_dims = (None, None)

        def _read_main_framebuffer(self, scene, flags):
            x, y, w, h = self.read_rect or (0, 0) + tuple(self._main_fb_dims)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
            depth = np.frombuffer(GL.glReadPixels(x, y, w, h, GL.GL_DEPTH_COMPONENT,
                                                  GL.GL_FLOAT), np.float32).reshape(h, w)
            rgba = np.frombuffer(GL.glReadPixels(x, y, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE),
                                 np.uint8).reshape(h, w, 4)
            return rgba[::-1], depth[::-1]          # rows top to bottom

    return _IdRenderer




class VisibilityRenderer(_VisibilityBase):
    """Rendered anchor visibility for one track (section 3.6), pyrender through EGL.

    Built once per track: one pyrender scene with one mesh node per
    ellipsoid (a shared unit icosphere, scaled by the radii through the node
    pose), an orthographic camera matching the plate pixel for pixel
    (``xmag``, ``ymag`` = half the plate size in world units, looking down -Z)
    and an offscreen renderer of the plate size. Per frame only node poses
    change (the ellipsoids and the camera's Z, which follows the creature so
    the depth range always holds it). Each segment's ellipsoids are drawn in
    an exact ID colour (``RenderFlags.SEG``: ``segment + 1`` in base 256,
    never black, which is the background).

    Depth: window depth ``d`` in 0..1 is linear in distance for an orthographic
    camera, so the front surface's world Z is
    ``z_camera - (znear + d * (zfar - znear))``. (pyrender's own readback
    applies the perspective conversion, wrong here; this class reads the
    buffer itself.)

    Parameters
    ----------
    model : Model
    plane : ImagePlane
    subdivisions : int or None, optional
        Icosphere subdivision level (1..5). None (default) picks the smallest
        level whose tessellation error, in pixels, is at most
        ``max_error_pixels`` for the largest radius of the anatomy (capped at 4).
    max_error_pixels : float, optional
        Tessellation error allowed when ``subdivisions`` is None, pixels.
        Default 0.25.
    adjacent_occlude : bool, optional
        Whether a segment's parent and children may hide its anchors (module
        notes). Default True, the plain rule.

    Raises
    ------
    RuntimeError (or a PyOpenGL/EGL error)
        When no EGL context can be made; :func:`make_visibility` catches it
        and falls back to :class:`AnalyticVisibility`.
    """

    method = "egl"

    def __init__(self, model: Model, plane: ImagePlane, *, subdivisions: int | None = None,
                 max_error_pixels: float = 0.25, adjacent_occlude: bool = True):
        super().__init__(model, plane, adjacent_occlude=adjacent_occlude)
        if subdivisions is not None and not (isinstance(subdivisions, (int, np.integer))
                                             and 1 <= subdivisions <= 5):
            raise InputError(f"subdivisions must be an integer in 1..5 or None, got {subdivisions!r}")
        if not max_error_pixels > 0:
            raise InputError(f"max_error_pixels must be positive, got {max_error_pixels}")
        self._closed = True                     # until the GL context exists
        anatomy = model.anatomy
        r_max = float(anatomy.radii.max()) if len(anatomy) else 0.0
        if subdivisions is None:
            subdivisions = 4
            for level in (1, 2, 3):
                if _unit_sphere_error(level) * r_max / plane.units_per_pixel <= max_error_pixels:
                    subdivisions = level
                    break
        self.subdivisions = int(subdivisions)
        self.error_pixels = _unit_sphere_error(self.subdivisions) * r_max / plane.units_per_pixel

        pyrender = import_pyrender()
        self._reach = self._model_reach(model)
        self._margin = 0.1 * self._reach + plane.units_per_pixel
        half_w, half_h = 0.5 * np.array(plane.world_size)
        self._znear = self._margin
        self._zfar = 3.0 * self._margin + 2.0 * self._reach
        self._scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0, 0, 0])
        mesh = _sphere_mesh(pyrender, self.subdivisions)
        self._nodes = [self._scene.add(mesh, name=str(name)) for name in anatomy.names]
        self._seg_map = {node: _segment_colour(s) for node, s in zip(self._nodes, anatomy.segments)}
        camera = pyrender.OrthographicCamera(xmag=half_w, ymag=half_h,
                                             znear=self._znear, zfar=self._zfar)
        self._camera = self._scene.add(camera, pose=np.eye(4))
        self._flags = pyrender.RenderFlags.SEG
        self._gl = open_offscreen(self, plane.width, plane.height)
        self._gl._renderer.__class__ = _id_renderer_class(pyrender)
        self._closed = False
        self._pose = np.tile(np.eye(4), (len(anatomy), 1, 1))
        self._camera_z = 0.0

    @staticmethod
    def _model_reach(model: Model) -> float:
        """Radius around the root joint holding the anatomy in any pose, world units."""
        hier, anatomy = model.hierarchy, model.anatomy
        path = np.zeros(len(hier))
        for i in range(1, len(hier)):
            path[i] = path[hier.parents[i]] + np.linalg.norm(hier.rest_offsets[i])
        if not len(anatomy):
            return 1.0
        reach = (path[anatomy.segments] + np.linalg.norm(anatomy.centers, axis=1)
                 + anatomy.radii.max(axis=1))
        return float(reach.max())

    def _render(self, world_rot, world_pos, rect):
        """Pose the scene and render; returns raw RGBA (h, w, 4) and depth (h, w) of rect."""
        self._check_open()
        wr, wp = _check_pose(self.model, world_rot, world_pos)
        centers, axes = ellipsoid_world(self.model, wr, wp)
        radii = self.model.anatomy.radii
        self._pose[:, :3, :3] = axes * radii[:, None, :]
        self._pose[:, :3, 3] = centers
        for node, pose in zip(self._nodes, self._pose):
            self._scene.set_pose(node, pose)
        top = float(np.max(centers[:, 2] + radii.max(axis=1))) if len(radii) else 0.0
        self._camera_z = top + 2.0 * self._margin
        cam = np.eye(4)
        cam[2, 3] = self._camera_z
        self._scene.set_pose(self._camera, cam)
        self._gl._renderer.read_rect = rect
        return self._gl.render(self._scene, flags=self._flags, seg_node_map=self._seg_map)

    def _depth_to_z(self, depth: np.ndarray) -> np.ndarray:
        """World Z from window depth (linear for an orthographic camera); -inf: none."""
        z = depth.astype(float)
        background = depth >= 1.0
        z *= -(self._zfar - self._znear)
        z += self._camera_z - self._znear
        z[background] = -np.inf
        return z

    def surface_image(self, world_rot, world_pos) -> tuple[np.ndarray, np.ndarray]:
        """Rendered segment-ID and front-Z images of the anatomy at a pose.

        Returns
        -------
        segments : ndarray of int32, shape (H, W)
            Front segment per pixel, -1 for none.
        z : ndarray, shape (H, W)
            World Z of the front surface, ``-inf`` for none.
        """
        rgba, depth = self._render(world_rot, world_pos, None)
        return _decode_colours(np.ascontiguousarray(rgba)), self._depth_to_z(depth)

    def visibility(self, world_rot, world_pos, anchor_segments, anchor_world) -> np.ndarray:
        """Visibility of anchors at a pose, from the ID render (module definition).

        Parameters
        ----------
        world_rot, world_pos : ndarray, shapes (N, 3, 3) and (N, 3)
            The frame's (predicted) pose as segment frames in world.
        anchor_segments : ndarray of int, shape (P,)
            Anchor segment per point, -1 for the world segment.
        anchor_world : ndarray, shape (P, 3)
            Anchor positions in world, world units.

        Returns
        -------
        ndarray of bool, shape (P,)
            True where visible (outside the plate counts as visible).
        """
        self._check_open()
        seg, pts = _check_anchors(self.model, anchor_segments, anchor_world)
        pixels, inside = anchor_pixels(self.plane, pts)
        visible = np.ones(len(seg), dtype=bool)
        if not np.any(inside):
            _check_pose(self.model, world_rot, world_pos)
            return visible
        px = pixels[inside]
        x0, y0 = px.min(axis=0)
        x1, y1 = px.max(axis=0) + 1
        # Only the rows and columns spanned by the anchors are read back (GL rows go up).
        rect = (int(x0), int(self.plane.height - y1), int(x1 - x0), int(y1 - y0))
        rgba, depth = self._render(world_rot, world_pos, rect)
        r, c = px[:, 1] - y0, px[:, 0] - x0
        fs = _decode_colours(rgba[r, c])
        fz = self._depth_to_z(depth[r, c])
        visible[inside] = ~hidden_mask(fs, fz, seg[inside], pts[inside, 2], parents=self._parents)
        return visible

    def close(self) -> None:
        """Free the GL context and its buffers (idempotent).

        pyrender's own ``OffscreenRenderer.delete`` calls ``eglTerminate`` on
        the display every EGL context of the process shares, which breaks
        every other live renderer; this destroys only its own context while
        other :class:`VisibilityRenderer` objects are open.
        """
        gl = getattr(self, "_gl", None)
        self._closed = True
        if gl is None:
            return
        self._gl = None
        close_offscreen(self, gl)

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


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
        except Exception as exc:     # any failure to make the GL context: fall back
            why = " ".join(f"{type(exc).__name__}: {exc}".split())
            warnings.warn(
                f"occlusion: no EGL/OpenGL context ({why}); using the analytic "
                f"ray/ellipsoid visibility instead. For rendered visibility install "
                f"{EGL_PACKAGES} (apt-get install) and set PYOPENGL_PLATFORM=egl.",
                OcclusionFallbackWarning, stacklevel=2)
    return AnalyticVisibility(model, plane,
                              adjacent_occlude=options.get("adjacent_occlude", True))
