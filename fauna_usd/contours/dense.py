"""Carrying fsnakes by dense optical flow with a forward-backward check.

Beyond the paper (section 3.2 carries snakes by copying, interpolating or
extrapolating): a dense flow field (OpenCV's Farneback, or DIS) is computed
forward and backward over one padded region around the snakes, not the whole
frame (the two fields at once, the backward one on a helper thread); each point moves by the forward flow at it, and the backward flow at
its destination should bring it home. The miss (the forward-backward error,
pixels) says how far the flow can be trusted there: it is large where the
point is occluded, where the surface leaves the view, at motion blur and on
textureless patches. :func:`flow_confidence` maps it to [0, 1].

Points are image pixels (x right, y down, origin at the top-left corner of
the top-left pixel), arrays ``(K, 2)``; flow fields are OpenCV's ``(H, W, 2)``
(dx, dy) per pixel centre, indexed ``[row, col]``. Pure numpy + OpenCV.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError

__all__ = [
    "FLOW_METHODS",
    "DenseFlow",
    "FlowCarry",
    "FlowSettings",
    "dense_carry",
    "flow_confidence",
    "flow_region",
]

FLOW_METHODS = ("farneback", "dis")


@dataclass(frozen=True)
class FlowSettings:
    """How the dense flow is computed.

    Parameters
    ----------
    method : {"farneback", "dis"}
        OpenCV's Farneback polynomial-expansion flow (``cv2.calcOpticalFlowFarneback``)
        or DIS (``cv2.DISOpticalFlow_create``, medium preset). Farneback is the
        default: on real footage with a panning camera DIS lets the background's
        motion bleed across the subject's boundary (benchmarks/CONTOURS_REAL.md).
    pad : float
        Pixels added on every side of the snakes' bounding box to make the
        flow region; at least the largest motion expected in one frame (48).
    levels : int
        Pyramid levels above the full image (Farneback, scale 0.5 a level, 4);
        motions up to about ``window * 2**levels / 4`` pixels are found.
    window : int
        Farneback averaging window, pixels (15): larger is smoother and
        steadier on noise and blur, smaller follows thin parts better.
    consistency : float
        Forward-backward error, pixels, at which :func:`flow_confidence` is
        0.5 (1.0).
    """

    method: str = "farneback"
    pad: float = 48.0
    levels: int = 4
    window: int = 15
    consistency: float = 1.0

    def __post_init__(self):
        if self.method not in FLOW_METHODS:
            raise InputError(f"flow method {self.method!r}, expected one of {FLOW_METHODS}")
        if not (np.isfinite(self.pad) and self.pad >= 0):
            raise InputError(f"flow pad {self.pad!r} px, expected a number >= 0")
        if int(self.levels) != self.levels or self.levels < 0:
            raise InputError(f"flow levels {self.levels!r}, expected an integer >= 0")
        if int(self.window) != self.window or self.window < 3:
            raise InputError(f"flow window {self.window!r} px, expected an integer >= 3")
        if not (np.isfinite(self.consistency) and self.consistency > 0):
            raise InputError(f"flow consistency {self.consistency!r} px, expected a number > 0")


@dataclass
class FlowCarry:
    """Points carried by :func:`dense_carry`.

    Attributes
    ----------
    points : ndarray (K, 2)
        Where the forward flow takes each point, pixels (kept on the plate).
    error : ndarray (K,)
        Forward-backward error, pixels (``inf`` where the flow left the region).
    confidence : ndarray (K,)
        :func:`flow_confidence` of ``error``, in [0, 1].
    """

    points: np.ndarray
    error: np.ndarray
    confidence: np.ndarray


def flow_confidence(error, consistency: float = 1.0) -> np.ndarray:
    """``1 / (1 + (error / consistency)**2)``: 1 for a perfect round trip, 0.5
    at ``consistency`` pixels of forward-backward error, 0 at ``inf``."""
    e = np.asarray(error, float)
    return np.where(np.isfinite(e), 1.0 / (1.0 + (e / consistency) ** 2), 0.0)


def _clamp(rounding, v, n: int) -> int:
    """``int(np.clip(np.floor(v), 0, n))`` (or ``np.ceil``) of a float ``v``, in Python
    (called per snake per frame: numpy's per-call overhead dominated)."""
    v = float(v)
    r = rounding(v) if math.isfinite(v) else v
    return int(min(max(r, 0), n))


def flow_region(points, shape, pad: float) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)``: pixel columns x0..x1-1 and rows y0..y1-1 covering
    every point of ``points`` (an (K, 2) array or a list of them) padded by
    ``pad`` pixels, within an image of ``shape`` (H, W)."""
    p = (
        np.concatenate([np.asarray(q, float).reshape(-1, 2) for q in points])
        if isinstance(points, (list, tuple))
        else np.asarray(points, float).reshape(-1, 2)
    )
    h, w = shape[:2]
    if not len(p):
        return 0, 0, w, h
    lo, hi = p.min(axis=0), p.max(axis=0)
    x0 = _clamp(math.floor, lo[0] - pad, w)
    y0 = _clamp(math.floor, lo[1] - pad, h)
    x1 = _clamp(math.ceil, hi[0] + pad, w)
    y1 = _clamp(math.ceil, hi[1] + pad, h)
    return x0, y0, max(x1, x0 + 1), max(y1, y0 + 1)


#: The thread the backward field is computed on while the caller computes the forward
#: one (:func:`_fields`); made on first use, and anew in a forked child (which has
#: the parent's pool object but not its thread).
_BACKWARD_POOL: ThreadPoolExecutor | None = None


def _forget_pool() -> None:
    global _BACKWARD_POOL
    _BACKWARD_POOL = None


os.register_at_fork(after_in_child=_forget_pool)


def _fields(a: np.ndarray, b: np.ndarray, s: FlowSettings) -> tuple[np.ndarray, np.ndarray]:
    """The forward (``a`` to ``b``) and backward flow fields, computed at once: the
    backward on a helper thread (OpenCV releases Python's lock), so on two cores the
    pair costs about the wall time of one. The fields are the ones computed one after
    the other (each call is independent and deterministic)."""
    global _BACKWARD_POOL
    if _BACKWARD_POOL is None:
        _BACKWARD_POOL = ThreadPoolExecutor(1, thread_name_prefix="fauna-flow")
    backward = _BACKWARD_POOL.submit(_field, b, a, s)
    try:
        forward = _field(a, b, s)
    finally:
        done = backward.result()  # waits (and raises its error) even if the forward failed
    return forward, done


def _field(a: np.ndarray, b: np.ndarray, s: FlowSettings) -> np.ndarray:
    if s.method == "dis":
        return cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None)
    return cv2.calcOpticalFlowFarneback(a, b, None, 0.5, int(s.levels), int(s.window), 3, 5, 1.2, 0)


def _sample(field: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples of ``field`` (h, w, C) at region pixels ``pts`` (K, 2), and
    whether each point is inside the field (pixel centres at +0.5)."""
    h, w = field.shape[:2]
    x = pts[:, 0] - 0.5
    y = pts[:, 1] - 0.5
    inside = (x >= -0.5) & (x <= w - 0.5) & (y >= -0.5) & (y <= h - 0.5) & np.isfinite(x + y)
    out = cv2.remap(
        field,
        np.where(inside, x, 0).astype(np.float32).reshape(1, -1),
        np.where(inside, y, 0).astype(np.float32).reshape(1, -1),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    ).reshape(len(pts), field.shape[2])
    return out.astype(float), inside


class DenseFlow:
    """Forward and backward flow between two grey frames over one region.

    Parameters
    ----------
    prev_grey, cur_grey : ndarray (H, W) uint8
        The previous and the current frame.
    points : ndarray (K, 2) or list of them
        The previous frame's points of every snake to carry (pixels): the
        region is their bounding box padded by ``settings.pad``.
    settings : FlowSettings, keyword-only
    """

    def __init__(
        self, prev_grey: np.ndarray, cur_grey: np.ndarray, points, *, settings: FlowSettings = FlowSettings()
    ):
        for name, img in (("prev_grey", prev_grey), ("cur_grey", cur_grey)):
            if not (isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 2):
                raise InputError(f"dense flow: {name} must be a (H, W) uint8 image")
        if prev_grey.shape != cur_grey.shape:
            raise InputError(f"dense flow: frames of shapes {prev_grey.shape} and {cur_grey.shape}")
        self.settings = settings
        self.shape = cur_grey.shape
        self.box = flow_region(points, self.shape, settings.pad)
        x0, y0, x1, y1 = self.box
        a = np.ascontiguousarray(prev_grey[y0:y1, x0:x1])
        b = np.ascontiguousarray(cur_grey[y0:y1, x0:x1])
        self.forward, self.backward = _fields(a, b, settings)
        self._prev = a
        self._tensor = None

    def along_share(self, points: np.ndarray) -> np.ndarray:
        """How well the previous frame fixes motion along a snake against across it.

        Per point, ``min(1, t^T S t / n^T S n)``: ``S`` the structure tensor of the
        previous frame (Sobel gradients, their products summed over Farneback's box
        of ``settings.window`` pixels), ``n`` and ``t`` the snake's normal and tangent
        there (:func:`fauna_usd.contours.params.polyline_normals` of ``points``). 0 on
        a straight edge of even colour (the aperture problem: no motion along it is
        seen there), 1 at a corner or in texture; 0 outside the flow's region.

        Parameters
        ----------
        points : ndarray (K, 2)
            One snake's points in the previous frame, pixels.

        Returns
        -------
        ndarray (K,)
            In [0, 1].
        """
        from .params import polyline_normals

        p = np.asarray(points, float).reshape(-1, 2)
        if len(p) < 2:
            return np.zeros(len(p))
        if self._tensor is None:
            g = self._prev.astype(np.float32)
            gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
            gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
            box = (int(self.settings.window),) * 2
            self._tensor = np.dstack([cv2.boxFilter(v, -1, box) for v in (gx * gx, gx * gy, gy * gy)])
        s, ok = _sample(self._tensor, p - np.array(self.box[:2], float))
        n = polyline_normals(p)
        t = np.stack([n[:, 1], -n[:, 0]], axis=1)
        ln = s[:, 0] * n[:, 0] ** 2 + 2.0 * s[:, 1] * n[:, 0] * n[:, 1] + s[:, 2] * n[:, 1] ** 2
        lt = s[:, 0] * t[:, 0] ** 2 + 2.0 * s[:, 1] * t[:, 0] * t[:, 1] + s[:, 2] * t[:, 1] ** 2
        r = np.where(ln > 1e-9, lt / np.where(ln > 1e-9, ln, 1.0), 1.0)
        return np.where(ok, np.clip(r, 0.0, 1.0), 0.0)

    def carry(self, points: np.ndarray) -> FlowCarry:
        """Carry ``points`` (K, 2), previous-frame pixels, to the current frame."""
        p = np.asarray(points, float).reshape(-1, 2)
        off = np.array(self.box[:2], float)
        d, ok = _sample(self.forward, p - off)
        q = p + d
        back, ok2 = _sample(self.backward, q - off)
        err = np.linalg.norm(q + back - p, axis=1)
        err[~(ok & ok2)] = np.inf
        q[~ok] = p[~ok]
        h, w = self.shape
        q = np.clip(q, 0.0, [w, h])
        return FlowCarry(q, err, flow_confidence(err, self.settings.consistency))


def dense_carry(
    points: np.ndarray,
    prev_grey: np.ndarray,
    cur_grey: np.ndarray,
    *,
    settings: FlowSettings = FlowSettings(),
) -> FlowCarry:
    """Carry one snake's ``points`` (K, 2) from ``prev_grey`` to ``cur_grey`` by
    dense flow over a region padded around them (:class:`DenseFlow`).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> a = (rng.random((80, 80)) * 255).astype(np.uint8)
    >>> import cv2; a = cv2.GaussianBlur(a, (0, 0), 2)
    >>> b = np.roll(a, 3, axis=1)                      # everything 3 px to the right
    >>> c = dense_carry(np.array([[40.0, 40.0], [30.0, 50.0]]), a, b)
    >>> bool(np.allclose(c.points, [[43, 40], [33, 50]], atol=0.3)), bool(c.error.max() < 0.3)
    (True, True)
    """
    return DenseFlow(prev_grey, cur_grey, points, settings=settings).carry(points)
