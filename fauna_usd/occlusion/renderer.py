"""Rendered visibility: the anatomy as a segment-ID image with pyrender, offscreen through EGL.

pyrender (and PyOpenGL, trimesh) are imported only when a
:class:`VisibilityRenderer` is made (:func:`fauna_usd.gl.import_pyrender`).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..gl import close_offscreen, import_pyrender, open_offscreen
from ..kinematics import Model, ellipsoid_world
from ..projection import ImagePlane
from .rule import _check_anchors, _check_pose, _VisibilityBase, anchor_pixels, hidden_mask


def _segment_colour(segment: int) -> tuple[int, int, int]:
    """RGB ID colour of a segment: ``segment + 1`` in base 256 (never black)."""
    i = int(segment) + 1
    return (i & 255, (i >> 8) & 255, (i >> 16) & 255)


def _decode_colours(rgb: np.ndarray) -> np.ndarray:
    """Segment index per pixel from ID colours ``(..., 3 or 4)`` uint8 (black, the
    background, is -1)."""
    rgb = np.asarray(rgb)
    if rgb.shape[-1] == 4 and rgb.dtype == np.uint8 and rgb.flags.c_contiguous:
        packed = rgb.view("<u4")[..., 0] & np.uint32(0xFFFFFF)  # alpha dropped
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
    requested rectangle, and clears and rasterises only that rectangle (a GL
    scissor box: the anchors' extent, not the plate); :class:`VisibilityRenderer`
    converts only what it needs. It relies on three private methods of pyrender 0.1.45 (pinned in
    pyproject.toml); the tests check the result against the analytic method.
    """
    from OpenGL import GL

    class _IdRenderer(pyrender.renderer.Renderer):
        read_rect = None  # (x, y, w, h) in GL window coordinates (origin bottom-left)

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
                GL.glFramebufferRenderbuffer(
                    GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self._main_cb
                )
                GL.glFramebufferRenderbuffer(
                    GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self._main_db
                )
                self._main_fb_ms = self._main_fb  # the forward pass draws here
                self._main_fb_dims = dims

        def _delete_main_framebuffer(self):
            if self._main_fb is not None:
                GL.glDeleteFramebuffers(1, [self._main_fb])
                GL.glDeleteRenderbuffers(2, [self._main_cb, self._main_db])
            self._main_fb = self._main_fb_ms = self._main_cb = self._main_db = None
            self._main_cb_ms = self._main_db_ms = None
            self._main_fb_dims = (None, None)

        def _configure_forward_pass_viewport(self, flags):
            # Clear and rasterise only the rectangle read back (a scissor box): its
            # pixels are the full render's, the rest of the plate costs nothing.
            super()._configure_forward_pass_viewport(flags)
            if self.read_rect is not None:
                GL.glEnable(GL.GL_SCISSOR_TEST)
                GL.glScissor(*(int(v) for v in self.read_rect))
            else:
                GL.glDisable(GL.GL_SCISSOR_TEST)

        def _forward_pass(self, scene, flags, seg_node_map=None):
            # pyrender 0.1.45's forward pass with, for SEG renders, the per-draw work that
            # does not change between draws done once: the program of each primitive looked
            # up once, and bound, with the camera's uniforms set, only when it changes (a
            # program keeps its uniforms). The same draws in the same order with the same
            # uniforms: the same pixels.
            if not flags & pyrender.RenderFlags.SEG:
                return super()._forward_pass(scene, flags, seg_node_map=seg_node_map)
            seg_node_map = {} if seg_node_map is None else seg_node_map
            self._configure_forward_pass_viewport(flags)
            GL.glClearColor(0.0, 0.0, 0.0, 1.0)
            GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
            GL.glDisable(GL.GL_MULTISAMPLE)
            V, P = self._get_camera_matrices(scene)
            cam_pos = scene.get_pose(scene.main_camera_node)[:3, 3]
            programs, program = {}, None
            for node in self._sorted_mesh_nodes(scene):
                mesh = node.mesh
                if not mesh.is_visible or node not in seg_node_map:
                    continue
                color = seg_node_map[node]
                if not isinstance(color, (list, tuple, np.ndarray)):
                    color = np.repeat(color, 3)
                else:
                    color = np.asanyarray(color)
                color = color / 255.0
                for primitive in mesh.primitives:
                    prog = programs.get(id(primitive))
                    if prog is None:
                        prog = programs[id(primitive)] = self._get_primitive_program(
                            primitive, flags, pyrender.constants.ProgramFlags.USE_MATERIAL
                        )
                    if prog is not program:
                        program = prog
                        program._bind()
                        program.set_uniform("V", V)
                        program.set_uniform("P", P)
                        program.set_uniform("cam_pos", cam_pos)
                    program.set_uniform("color", color)
                    self._bind_and_draw_primitive(
                        primitive=primitive, pose=scene.get_pose(node), program=program, flags=flags
                    )
                    self._reset_active_textures()
            if program is not None:
                program._unbind()
            GL.glFlush()
            if flags & pyrender.RenderFlags.OFFSCREEN:
                return self._read_main_framebuffer(scene, flags)
            return None

        def _read_main_framebuffer(self, scene, flags):
            x, y, w, h = self.read_rect or (0, 0) + tuple(self._main_fb_dims)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
            depth = np.frombuffer(
                GL.glReadPixels(x, y, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT), np.float32
            ).reshape(h, w)
            rgba = np.frombuffer(
                GL.glReadPixels(x, y, w, h, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE), np.uint8
            ).reshape(h, w, 4)
            return rgba[::-1], depth[::-1]  # rows top to bottom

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
        Whether a segment's parent and children may hide its anchors
        (:mod:`fauna_usd.occlusion.rule`). Default True, the plain rule.

    Raises
    ------
    RuntimeError (or a PyOpenGL/EGL error)
        When no EGL context can be made; :func:`fauna_usd.occlusion.make_visibility`
        catches it and falls back to :class:`fauna_usd.occlusion.AnalyticVisibility`.
    """

    method = "egl"

    def __init__(
        self,
        model: Model,
        plane: ImagePlane,
        *,
        subdivisions: int | None = None,
        max_error_pixels: float = 0.25,
        adjacent_occlude: bool = True,
    ):
        super().__init__(model, plane, adjacent_occlude=adjacent_occlude)
        if subdivisions is not None and not (
            isinstance(subdivisions, (int, np.integer)) and 1 <= subdivisions <= 5
        ):
            raise InputError(f"subdivisions must be an integer in 1..5 or None, got {subdivisions!r}")
        if not max_error_pixels > 0:
            raise InputError(f"max_error_pixels must be positive, got {max_error_pixels}")
        self._closed = True  # until the GL context exists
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
        camera = pyrender.OrthographicCamera(xmag=half_w, ymag=half_h, znear=self._znear, zfar=self._zfar)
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
        reach = path[anatomy.segments] + np.linalg.norm(anatomy.centers, axis=1) + anatomy.radii.max(axis=1)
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
        """Visibility of anchors at a pose, from the ID render (:mod:`fauna_usd.occlusion.rule`).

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
