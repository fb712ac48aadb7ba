"""The silhouette term of the joint refinement: the projected model should fill a matte and stay inside it.

Pure numpy and OpenCV (issue 15, item 3). Where a frame has a matte (1 the
subject, 0 the background; ingest ``--mattes``, a keyer or a background
model), the refinement (:mod:`fauna_usd.solve._refine`) adds two sets of
residuals to its objective, both on the *union* outline of the model's
projected ellipsoids (the matte is the union of the body, so an outline
point inside another ellipsoid's projection says nothing):

* **stay inside**: every union-outline point of the model, at its distance
  outside the matte (one-sided: 0 inside), through a distance transform of
  the matte read bilinearly (its gradient gives the Jacobian);
* **fill**: every sample of the matte's outline pulls the nearest
  union-outline point of the model toward it, along the model outline's
  normal there (a chamfer from the matte side, point to line), so a limb
  no snake pulls is drawn into the part of the matte nothing covers.

Both are robust: a distance ``d`` (pixels) enters as ``rho(d)``, Huber's
loss with cut-off ``c`` written as a residual (``d`` up to ``c``,
``sqrt(c (2 d - c))`` beyond), so one sample pulls at most as hard as a
point ``c`` away however wrong the matte is there. ``c`` is per segment,
:data:`HUBER_K` times the larger of ``sigma_px`` and the robust spread of
its samples' distances at the refinement's start (:meth:`Silhouette.robust_scales`). Each sample counts ``weight`` contour points (residuals in world
units, as the snakes' points). The outline of an ellipsoid ``c + M u``
(``|u| = 1``, ``M`` its axes times its radii) seen along Z is the ellipse
``c_xy + L v`` (``L L^T = M_xy M_xy^T``, ``|v| = 1``); its rim point is
``c + M M_xy^T L^-T v``. The Jacobian treats the rim points as material
points of their segments for one step (the rim slides on the surface, to
first order along the outline), and the matches of the fill term as fixed;
the refinement accepts a step only where the objective, recomputed
exactly, falls.

Pixels: x right, y down, origin at the top-left corner of the top-left
pixel (pixel centres at +0.5); world: X right, Y up, the plate centred on Z.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import cKDTree

from .. import rotations as rot
from ..errors import InputError

__all__ = ["Silhouette"]

#: Outline samples of the matte and of each ellipsoid are about this far apart, pixels.
DEFAULT_SPACING_PX = 4.0
#: Floor of the silhouette distances' noise scale, pixels: a keyed matte's edge is found to
#: about a pixel or two and the ellipsoids differ from the body's shape by a few.
DEFAULT_SIGMA_PX = 2.0
#: Huber's cut-off in multiples of the scale (the usual 95 %-efficiency constant).
HUBER_K = 1.345


def _huber(d: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:
    """Huber's loss as a residual, ``sqrt(2 rho(d))``, and its derivative, for ``d >= 0``."""
    big = d > c
    r = np.where(big, np.sqrt(np.maximum(c * (2.0 * d - c), 0.0)), d)
    dr = np.where(big, c / np.maximum(r, 1e-12), 1.0)
    return r, dr


def _without_specks(inside: np.ndarray, min_area: float) -> np.ndarray:
    """``inside`` (H, W) uint8 0/1 without regions or holes of fewer than ``min_area`` pixels.

    A keyer's speckle (isolated pixels keyed in or out) has no shape of one
    outline sample's worth (``spacing_px`` squared), yet thousands of specks
    would each add outline samples, and pulls, to the fill term: they are
    removed (8-connected regions) and filled (4-connected holes) first.
    """
    out = inside.copy()
    _, lab, stats, _ = cv2.connectedComponentsWithStats(out, connectivity=8)
    small = stats[:, cv2.CC_STAT_AREA] < min_area
    small[0] = False  # label 0: the background
    out[small[lab]] = 0
    _, lab, stats, _ = cv2.connectedComponentsWithStats(1 - out, connectivity=4)
    small = stats[:, cv2.CC_STAT_AREA] < min_area
    small[0] = False  # label 0: the subject
    out[small[lab]] = 1
    return out


class Silhouette:
    """A frame's matte, ready for the refinement's silhouette residuals.

    Parameters
    ----------
    matte : ndarray, shape (H, W)
        0..1 (values of 0.5 and above are the subject), the plate's size. Regions
        and holes smaller than ``spacing_px`` squared (a keyer's speckle) are
        ignored.
    plane : fauna_usd.projection.ImagePlane
    model : fauna_usd.kinematics.Model
        The creature whose ellipsoids are projected (with its proportions).
    weight : float
        Contour points each outline sample counts as (> 0).
    sigma_px : float
        Huber scale of the distances, pixels (:data:`DEFAULT_SIGMA_PX`).
    spacing_px : float
        Spacing of the outline samples, pixels (:data:`DEFAULT_SPACING_PX`).

    Raises
    ------
    InputError
        A matte of another size than the plate, a non-positive weight,
        scale or spacing.
    """

    def __init__(
        self,
        matte,
        plane,
        model,
        *,
        weight: float = 1.0,
        sigma_px: float = DEFAULT_SIGMA_PX,
        spacing_px: float = DEFAULT_SPACING_PX,
    ):
        m = np.asarray(matte, dtype=np.float32)
        if m.shape != (plane.height, plane.width):
            raise InputError(f"the matte is {m.shape[::-1]} (W, H), expected {(plane.width, plane.height)}")
        for name, v in (("weight", weight), ("sigma_px", sigma_px), ("spacing_px", spacing_px)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"silhouette {name} must be positive, got {v!r}")
        self.plane, self.upp = plane, float(plane.units_per_pixel)
        self.sw, self.sigma, self.spacing = float(np.sqrt(weight)), float(sigma_px), float(spacing_px)
        inside = _without_specks((m >= 0.5).astype(np.uint8), self.spacing**2)
        # Distance (px) of each pixel centre outside the matte from the matte, 0 inside.
        if inside.any():
            dt = cv2.distanceTransform(1 - inside, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
            self.dist_out = np.maximum(dt - 0.5, 0.0) * (dt > 0)
        else:
            self.dist_out = np.zeros(m.shape, np.float32)
        self.matte_xy = self._matte_outline(inside)
        a = model.anatomy
        self.seg = a.segments.copy()
        self.centres = a.centers.copy()
        self.frames = rot.to_matrix(a.orientations) * a.radii[:, None, :]  # (E, 3, 3): M in the segment
        # Samples per ellipsoid, fixed: its largest outline is at most 2 pi r_max long.
        per = np.ceil(2 * np.pi * a.radii.max(axis=1) / self.upp / self.spacing).astype(int)
        per = np.clip(per, 8, 256)
        self.sample_e = np.repeat(np.arange(len(a)), per)
        self.sample_t = np.concatenate([2 * np.pi * (np.arange(k) + 0.5) / k for k in per])
        self.samples_per_segment = np.bincount(self.seg[self.sample_e], minlength=len(model.hierarchy))

    def _matte_outline(self, inside: np.ndarray) -> np.ndarray:
        """World ``(M, 2)`` samples of the matte's outline (outer and hole boundaries), about
        ``spacing`` apart, none on the plate's border (the frame cuts the body there)."""
        cs, _ = cv2.findContours(inside, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        h, w = inside.shape
        out = []
        for c in cs:
            p = c[:, 0, :].astype(float) + 0.5
            if len(p) < 3:
                continue
            seg = np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1)
            s = np.concatenate([[0.0], np.cumsum(seg)])[:-1]
            keep = np.unique(np.searchsorted(s, np.arange(0.0, s[-1] + seg[-1], self.spacing)))
            p = p[np.minimum(keep, len(p) - 1)]
            border = (p[:, 0] < 1.5) | (p[:, 1] < 1.5) | (p[:, 0] > w - 1.5) | (p[:, 1] > h - 1.5)
            out.append(p[~border])
        px = np.concatenate(out) if out else np.zeros((0, 2))
        return self.plane.pixels_to_world(px)[:, :2]

    # -- the model's outline -------------------------------------------------
    def outline(self, wr: np.ndarray, wp: np.ndarray):
        """The model's union outline at a pose.

        Parameters
        ----------
        wr, wp : ndarray, shapes (N, 3, 3) and (N, 3)
            Segment frames in world (:func:`fauna_usd.kinematics.forward_kinematics`).

        Returns
        -------
        points : ndarray, shape (Q, 3)
            Rim points on the union outline, world units.
        segments : ndarray of int, shape (Q,)
            Their segments.
        normals : ndarray, shape (Q, 2)
            The outline's outward unit normals there (world X, Y).
        """
        R = wr[self.seg]
        c = np.einsum("eij,ej->ei", R, self.centres) + wp[self.seg]  # (E, 3)
        M = R @ self.frames  # (E, 3, 3)
        C = M[:, :2] @ np.swapaxes(M[:, :2], 1, 2)  # (E, 2, 2)
        L = np.linalg.cholesky(C + 1e-18 * np.eye(2))
        Linv = np.linalg.inv(L)
        e, t = self.sample_e, self.sample_t
        v = np.stack([np.cos(t), np.sin(t)], axis=1)
        # rim in the unit sphere: u = M_xy^T L^-T v
        u = np.einsum("eji,ej->ei", M[e, :2], np.einsum("eji,ej->ei", Linv[e], v))
        X = np.einsum("eij,ej->ei", M[e], u) + c[e]
        nrm = np.einsum("eji,ej->ei", Linv[e], v)  # L^-T v: the gradient of the quadratic form
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        # Union: not inside another ellipsoid's projection (|L^-1 (x - c)| < 1).
        dx, dy = X[:, None, 0] - c[None, :, 0], X[:, None, 1] - c[None, :, 1]  # (Q, E)
        q0 = Linv[None, :, 0, 0] * dx + Linv[None, :, 0, 1] * dy
        q1 = Linv[None, :, 1, 0] * dx + Linv[None, :, 1, 1] * dy
        inner = q0 * q0 + q1 * q1 < 1.0 - 1e-9
        inner[np.arange(len(e)), e] = False
        on = ~inner.any(axis=1)
        return X[on], self.seg[e[on]], nrm[on]

    # -- residuals -------------------------------------------------------------
    def _lookup(self, px: np.ndarray):
        """Bilinear distance outside the matte (px) at pixel positions ``(Q, 2)`` and its
        gradient ``(Q, 2)`` (per pixel, x right, y down); beyond the plate, its edge's."""
        d = self.dist_out
        h, w = d.shape
        x = np.clip(px[:, 0] - 0.5, 0.0, w - 1.000001)
        y = np.clip(px[:, 1] - 0.5, 0.0, h - 1.000001)
        x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
        x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
        fx, fy = x - x0, y - y0
        a, b, c, e = d[y0, x0], d[y0, x1], d[y1, x0], d[y1, x1]
        val = (1 - fy) * ((1 - fx) * a + fx * b) + fy * ((1 - fx) * c + fx * e)
        gx = (1 - fy) * (b - a) + fy * (e - c)
        gy = (1 - fx) * (c - a) + fx * (e - b)
        return val, np.stack([gx, gy], axis=1)

    def _distances(self, wr, wp, world):
        """Both terms' distances (pixels) at a pose, with what their residuals need."""
        X, segs, nrm = self.outline(wr, wp)
        if world is None:
            Rw, tw = np.eye(2), np.zeros(2)
        else:
            c, s = np.cos(world[1]), np.sin(world[1])
            Rw, tw = np.array([[c, -s], [s, c]]), np.asarray(world[0], float)
        img = X[:, :2] @ Rw.T + tw  # plate (world) X, Y
        d, g = self._lookup(self.plane.world_to_pixels(img))  # stay inside
        k = np.zeros(0, int)
        dn, n_img = np.zeros(0), np.zeros((0, 2))
        if len(self.matte_xy) and len(X):
            # Fill: each matte outline sample pulls its nearest model outline point, along
            # the outline's normal there (the samples' spacing along it is no error).
            # A k-d tree of the model's outline (Q points) queried by the M matte samples:
            # O(M log Q), where a table of all M x Q distances cost 70 ms a call at M = 12,000.
            k = cKDTree(img).query(self.matte_xy)[1]
            n_img = nrm[k] @ Rw.T
            dn = np.sum((img[k] - self.matte_xy) * n_img, axis=1) / self.upp  # px, + outside
        return X, segs, Rw, d, g, k, dn, n_img

    def robust_scales(self, wr: np.ndarray, wp: np.ndarray, world=None) -> np.ndarray:
        """Per segment, the Huber scale of its samples' distances at a pose, pixels.

        ``HUBER_K`` times the larger of ``sigma_px`` and ``1.4826`` times the
        median distance of the segment's samples (both terms; the passes'
        robust scale, :func:`fauna_usd.solve.robust_weights`): a segment off
        its matte as a whole is pulled fully, the few samples where the matte
        and the model's shape disagree are bounded. The refinement fixes them
        at its start pose, so its objective does not change under it.
        """
        X, segs, _, d, _, k, dn, _ = self._distances(wr, wp, world)
        seg_all = np.concatenate([segs, segs[k]])
        dist = np.concatenate([d, np.abs(dn)])
        out = np.full(len(self.samples_per_segment), self.sigma)
        for s_ in np.unique(seg_all):
            out[s_] = max(self.sigma, 1.4826 * float(np.median(dist[seg_all == s_])))
        return HUBER_K * out

    def residuals(self, wr: np.ndarray, wp: np.ndarray, world=None, scales=None):
        """The silhouette residuals at a pose and their linearisation.

        Parameters
        ----------
        wr, wp : ndarray
            Segment frames in world.
        world : tuple (translation (2,), rotation) or None
            The world (camera) motion of the frame (:func:`fauna_usd.solve.solve_frame`):
            a model point ``a`` is seen on the plate at ``R(rotation) a + translation``.
        scales : ndarray, shape (N,), optional
            Huber scale per segment, pixels (:meth:`robust_scales`); default
            ``HUBER_K * sigma_px`` everywhere.

        Returns
        -------
        r : ndarray, shape (R,)
            Residuals, world units (``sqrt(weight)`` times the Huber residual of
            each distance, pixels times units per pixel; the fill term signed,
            along the model outline's normal).
        points : ndarray, shape (Q, 3)
            The union-outline rim points, world units (model frame).
        segments : ndarray of int, shape (Q,)
        rows : ndarray of int, shape (R,)
            The point each residual depends on.
        grads : ndarray, shape (R, 2)
            ``d r / d (point X, Y)`` (model frame), per residual.
        """
        X, segs, Rw, d, g, k, dn, n_img = self._distances(wr, wp, world)
        c = np.full(len(X), HUBER_K * self.sigma) if scales is None else np.asarray(scales, float)[segs]
        rin, drin = _huber(d, c)
        g_in = (self.sw * drin)[:, None] * np.stack([g[:, 0], -g[:, 1]], axis=1) @ Rw
        rf, drf = _huber(np.abs(dn), c[k])
        r = np.concatenate([self.sw * self.upp * rin, self.sw * self.upp * np.sign(dn) * rf])
        grads = np.concatenate([g_in, (self.sw * drf)[:, None] * n_img @ Rw])
        return r, X, segs, np.concatenate([np.arange(len(X)), k]), grads

    def energy(self, wr: np.ndarray, wp: np.ndarray, world=None, scales=None) -> float:
        """The silhouette part of the refinement's objective, world units squared."""
        r = self.residuals(wr, wp, world, scales)[0]
        return float(r @ r)
