"""Visibility by ray/ellipsoid intersection in numpy (no GL): the cross-check and the fallback.

Rays run along world Z through pixel centres; see :mod:`fauna_usd.occlusion.rule`
for the hidden-anchor rule it implements.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..kinematics import Model, ellipsoid_world
from ..projection import ImagePlane
from .rule import _check_anchors, _check_pose, _VisibilityBase, anchor_pixels, hidden_mask


def front_surface(
    model: Model, world_rot: np.ndarray, world_pos: np.ndarray, xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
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
    b = np.swapaxes(axes, -1, -2) / model.anatomy.radii[:, :, None]  # (E, 3, 3)
    v = b[:, :, 2]  # (E, 3)
    u0 = np.einsum("eij,pj->pei", b[:, :, :2], q) - np.einsum("eij,ej->ei", b, centers)[None]  # (P, E, 3)
    a = np.einsum("ei,ei->e", v, v)[None]  # (1, E)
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


def _pixel_centres(plane: ImagePlane, pixels: np.ndarray) -> np.ndarray:
    return plane.pixels_to_world(pixels + 0.5)[..., :2]


def analytic_visibility(
    model: Model,
    world_rot: np.ndarray,
    world_pos: np.ndarray,
    plane: ImagePlane,
    anchor_segments: np.ndarray,
    anchor_world: np.ndarray,
    *,
    adjacent_occlude: bool = True,
) -> np.ndarray:
    """Visibility of anchors by ray/ellipsoid intersection (section 3.6), numpy only.

    Implements the rule of :mod:`fauna_usd.occlusion.rule`: the ray runs through the centre of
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
        Whether a segment's parent and children may hide its anchors
        (:mod:`fauna_usd.occlusion.rule`; default True, the plain rule).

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


def analytic_surface_image(
    model: Model, world_rot: np.ndarray, world_pos: np.ndarray, plane: ImagePlane, *, rows_per_chunk: int = 64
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


def analytic_segment_image(
    model: Model, world_rot: np.ndarray, world_pos: np.ndarray, plane: ImagePlane
) -> np.ndarray:
    """Segment-ID image ``(H, W)`` int32 (-1: no anatomy), analytic method."""
    return analytic_surface_image(model, world_rot, world_pos, plane)[0]


class AnalyticVisibility(_VisibilityBase):
    """The analytic method behind the renderer's interface (no GL needed).

    Parameters
    ----------
    model : Model
    plane : ImagePlane
    adjacent_occlude : bool, optional
        See :class:`fauna_usd.occlusion.VisibilityRenderer`.
    """

    method = "analytic"

    def visibility(self, world_rot, world_pos, anchor_segments, anchor_world) -> np.ndarray:
        """See :func:`analytic_visibility`."""
        self._check_open()
        return analytic_visibility(
            self.model,
            world_rot,
            world_pos,
            self.plane,
            anchor_segments,
            anchor_world,
            adjacent_occlude=self.adjacent_occlude,
        )

    def surface_image(self, world_rot, world_pos) -> tuple[np.ndarray, np.ndarray]:
        """See :func:`analytic_surface_image`."""
        self._check_open()
        return analytic_surface_image(self.model, world_rot, world_pos, self.plane)
