"""Shaded renders of a creature over a background, for synthetic shots.

pyrender, offscreen through EGL, with an orthographic camera that matches
the plate pixel for pixel (looking down -Z; world Y up), or a perspective
lens (:class:`PerspectiveLens`, the 35 mm-equivalent focal length of a
synthetic shot that tests the orthographic tracker honestly). Each segment's
ellipsoids get a flat, distinct colour lit by a key and a fill light, so
the silhouettes carry both intensity and hue edges, as in real footage of
a figure against a background.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .gl import close_offscreen, import_pyrender, open_offscreen
from .kinematics import Model, ellipsoid_world
from .projection import ImagePlane

#: Width of the 35 mm film frame, millimetres (a "35 mm-equivalent" focal length
#: gives the horizontal field of view of a lens of that focal length on it).
FILM_WIDTH_MM = 36.0


@dataclass(frozen=True)
class PerspectiveLens:
    """A pinhole camera on the world Z axis looking down -Z at the plate.

    Its horizontal field of view is that of a ``focal_mm`` lens on a
    :data:`FILM_WIDTH_MM` wide frame, ``2 atan(18 / focal_mm)``, across the
    plate's width; it stands at the distance where the world plane ``Z = 0``
    maps onto the plate exactly as the orthographic plate does, so only depth
    (the body's relief about ``Z = 0``) makes the two differ: a point at depth
    ``Z`` appears ``d / (d - Z)`` times farther from the plate centre.

    Parameters
    ----------
    plane : ImagePlane
    focal_mm : float
        35 mm-equivalent focal length, millimetres (> 0).
    """

    plane: ImagePlane
    focal_mm: float

    def __post_init__(self):
        if not (np.isfinite(self.focal_mm) and self.focal_mm > 0):
            raise InputError(f"focal length must be a positive number of millimetres, got {self.focal_mm}")

    @property
    def distance(self) -> float:
        """Camera distance from the plane Z = 0, world units."""
        return 0.5 * self.plane.world_size[0] * self.focal_mm / (0.5 * FILM_WIDTH_MM)

    @property
    def yfov(self) -> float:
        """Vertical field of view, radians."""
        return 2.0 * np.arctan(0.5 * self.plane.world_size[1] / self.distance)

    def world_to_pixels(self, p: np.ndarray) -> np.ndarray:
        """Pixel positions ``(..., 2)`` of world points ``(..., 3)`` through the lens."""
        p = np.asarray(p, dtype=float)
        d = self.distance
        k = d / (d - p[..., 2])
        return self.plane.world_to_pixels(np.stack([p[..., 0] * k, p[..., 1] * k], axis=-1))


class ShadedRenderer:
    """Renders a model at a pose into an RGB image and a coverage mask.

    Parameters
    ----------
    model : Model
    plane : ImagePlane
    colors : ndarray (N, 3), optional
        RGB 0..1 per segment (default: distinct hues).
    lens : PerspectiveLens, optional
        Render through this lens instead of the orthographic plate camera.
    """

    def __init__(
        self,
        model: Model,
        plane: ImagePlane,
        colors: np.ndarray | None = None,
        lens: PerspectiveLens | None = None,
    ):
        import trimesh

        from .stage.model_io import segment_colors  # colour table only

        pr = import_pyrender()
        self.model, self.plane = model, plane
        n = len(model.hierarchy)
        colors = segment_colors(n) if colors is None else np.asarray(colors, float)
        self.scene = pr.Scene(bg_color=[0, 0, 0, 0], ambient_light=[0.35, 0.35, 0.35])
        sphere = trimesh.creation.icosphere(subdivisions=3)
        self.nodes = []
        for _e, s in enumerate(model.anatomy.segments):
            mat = pr.MetallicRoughnessMaterial(
                baseColorFactor=[*colors[s], 1.0], metallicFactor=0.0, roughnessFactor=0.8
            )
            mesh = pr.Mesh.from_trimesh(sphere, material=mat, smooth=True)
            self.nodes.append(self.scene.add(mesh))
        hw, hh = 0.5 * np.array(plane.world_size)
        self.reach = 10.0 * max(hw, hh)
        if lens is None:
            cam = pr.OrthographicCamera(xmag=hw, ymag=hh, znear=0.01, zfar=2.0 * self.reach)
            self.camera = self.scene.add(cam, pose=self._cam_pose())
        else:
            cam = pr.PerspectiveCamera(
                yfov=lens.yfov, aspectRatio=hw / hh, znear=0.01 * lens.distance, zfar=10.0 * lens.distance
            )
            pose = np.eye(4)
            pose[2, 3] = lens.distance
            self.camera = self.scene.add(cam, pose=pose)
        key = pr.DirectionalLight(color=np.ones(3), intensity=2.5)
        fill = pr.DirectionalLight(color=np.ones(3), intensity=1.0)
        self.scene.add(key, pose=self._look(np.array([0.4, 0.6, 1.0])))
        self.scene.add(fill, pose=self._look(np.array([-0.6, -0.2, 0.8])))
        self.renderer = open_offscreen(self, plane.width, plane.height)

    def _cam_pose(self) -> np.ndarray:
        pose = np.eye(4)
        pose[2, 3] = self.reach
        return pose

    @staticmethod
    def _look(direction: np.ndarray) -> np.ndarray:
        """Pose of a directional light shining along ``-direction``."""
        z = direction / np.linalg.norm(direction)
        x = np.cross([0.0, 1.0, 0.0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, y, z
        return pose

    def render(self, world_rot: np.ndarray, world_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RGB float32 ``(H, W, 3)`` in 0..1 and coverage bool ``(H, W)`` at a pose."""
        pr = import_pyrender()
        centers, axes = ellipsoid_world(self.model, world_rot, world_pos)
        radii = self.model.anatomy.radii
        for node, c, ax, r in zip(self.nodes, centers, axes, radii):
            pose = np.eye(4)
            pose[:3, :3] = ax * r[None, :]
            pose[:3, 3] = c
            self.scene.set_pose(node, pose)
        color, depth = self.renderer.render(self.scene, flags=pr.RenderFlags.RGBA)
        return color[..., :3].astype(np.float32) / 255.0, depth > 0

    def close(self) -> None:
        """Free the GL context (idempotent; other live renderers keep working)."""
        gl, self.renderer = self.renderer, None
        close_offscreen(self, gl)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def cluttered_background(width: int, height: int, *, seed: int = 0, shapes: int = 40) -> np.ndarray:
    """A deterministic textured, cluttered background, float32 RGB ``(H, W, 3)``.

    Smooth colour gradients, random rectangles and discs and fine noise:
    edges everywhere, so snakes are tested against clutter, not a blank wall.
    """
    import cv2

    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    base = np.stack(
        [
            0.35 + 0.15 * np.sin(xx / (width / 3.0) + k) * np.cos(yy / (height / 2.5) + 2 * k)
            for k in range(3)
        ],
        axis=-1,
    )
    img = np.ascontiguousarray(base.astype(np.float32))
    for _ in range(shapes):
        c = tuple(float(v) for v in rng.uniform(0.15, 0.6, 3))
        if rng.random() < 0.5:
            x0, y0 = rng.integers(0, width), rng.integers(0, height)
            cv2.rectangle(
                img,
                (int(x0), int(y0)),
                (int(x0 + rng.integers(5, width // 4)), int(y0 + rng.integers(5, height // 4))),
                c,
                -1,
                cv2.LINE_AA,
            )
        else:
            cv2.circle(
                img,
                (int(rng.integers(0, width)), int(rng.integers(0, height))),
                int(rng.integers(3, max(4, height // 10))),
                c,
                -1,
                cv2.LINE_AA,
            )
    img += rng.normal(0.0, 0.02, img.shape).astype(np.float32)
    return np.clip(cv2.GaussianBlur(img, (0, 0), 0.7), 0.0, 1.0)
