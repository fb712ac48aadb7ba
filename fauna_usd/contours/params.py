"""Per-snake settings and the reference shape (paper section 3.2).

:class:`SnakeParams` mirrors the FaunaSnake weights and flags of
schemas/schema.usda; :class:`Reference` holds what section 3.2 stores in
"certain frames": edge lengths, angles between edges and the hue at each
contour point. Points are image pixels (x right, y down, origin at the
top-left corner of the top-left pixel). Pure numpy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

PROPAGATIONS = ("copy", "interpolate", "extrapolate", "flow", "model", "dense")
LENGTH_MODES = ("absolute", "relative")


@dataclass(frozen=True)
class SnakeParams:
    """Weights and flags of one fsnake (FaunaSnake ``fauna:*`` attributes).

    Parameters
    ----------
    intensity, hue, gravity : float
        External force weights (``fauna:weight:intensity|hue|gravity``).
    gravity_direction : (float, float)
        Image pixels, x right, y down; normalised when used.
    length, angle : float
        Internal force weights (``fauna:weight:length|angle``).
    length_mode : {"absolute", "relative"}
        Keep absolute edge lengths or their ratios to the neighbouring edges.
    snap_iterations : int
        Maximum snapping iterations per frame.
    rigid : bool
        Carried between frames as one rotation + translation.
    propagation : {"copy", "interpolate", "extrapolate", "flow", "model", "dense"}
        How points reach a frame with no user points ("flow": Lucas-Kanade;
        "model": LK across the snake, the anchors' motion along it; "dense":
        dense flow with a forward-backward check, fused with the anchors'
        motion by their uncertainties, :mod:`fauna_usd.contours.dense`).
    lost_threshold : float
        A tracked point whose confidence (0..1,
        :mod:`fauna_usd.contours.confidence`) is below this is lost
        (``fauna:lostThreshold``, 0.2).
    """

    intensity: float = 1.0
    hue: float = 0.0
    gravity: float = 0.0
    gravity_direction: tuple = (0.0, 1.0)
    length: float = 0.2
    length_mode: str = "absolute"
    angle: float = 0.2
    snap_iterations: int = 30
    rigid: bool = False
    propagation: str = "dense"
    lost_threshold: float = 0.2

    def __post_init__(self):
        for name in ("intensity", "hue", "gravity", "length", "angle"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise InputError(f"fauna:weight:{name}: got {v!r}, expected a finite number")
        g = np.asarray(self.gravity_direction, dtype=float)
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise InputError(f"fauna:gravityDirection: got {self.gravity_direction!r}, "
                             "expected two finite numbers")
        if self.gravity != 0 and not np.any(g):
            raise InputError("fauna:gravityDirection is (0, 0) but fauna:weight:gravity is not 0")
        if self.length_mode not in LENGTH_MODES:
            raise InputError(f"fauna:lengthMode: got {self.length_mode!r}, expected one of "
                             f"{LENGTH_MODES}")
        if self.propagation not in PROPAGATIONS:
            raise InputError(f"fauna:propagation: got {self.propagation!r}, expected one of "
                             f"{PROPAGATIONS}")
        if not (np.isfinite(self.lost_threshold) and 0.0 <= self.lost_threshold <= 1.0):
            raise InputError(f"fauna:lostThreshold: got {self.lost_threshold!r}, expected a "
                             "number in [0, 1]")
        if int(self.snap_iterations) != self.snap_iterations or self.snap_iterations < 0:
            raise InputError(f"fauna:snapIterations: got {self.snap_iterations!r}, expected an "
                             "integer >= 0")

    @property
    def gravity_unit(self) -> np.ndarray:
        """The gravity direction as a unit vector (zero when unset)."""
        g = np.asarray(self.gravity_direction, dtype=float)
        n = np.linalg.norm(g)
        return g / n if n > 0 else np.zeros(2)


def check_points(points, *, what: str = "points", min_points: int = 2,
                 shape: tuple | None = None) -> np.ndarray:
    """Validate contour points: a finite ``(K, 2)`` array with K >= ``min_points``.

    ``shape`` = (width, height) additionally requires every point on the
    plate (0 <= x <= width, 0 <= y <= height).
    """
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what}: not numeric ({exc})") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"{what}: expected (K, 2) pixel positions, got shape {p.shape}")
    if p.shape[0] < min_points:
        raise InputError(f"{what}: a snake needs at least {min_points} points, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{what}: holds NaN or infinite coordinates")
    if shape is not None:
        w, h = shape
        bad = np.nonzero((p[:, 0] < 0) | (p[:, 0] > w) | (p[:, 1] < 0) | (p[:, 1] > h))[0]
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{what}: point {i} at ({p[i, 0]:g}, {p[i, 1]:g}) is outside the "
                             f"{w}x{h} plate (expected 0 <= x <= {w}, 0 <= y <= {h})")
    return p


def edge_lengths(points: np.ndarray) -> np.ndarray:
    """Lengths (K-1,) of the edges of an open polyline (K, 2), pixels."""
    return np.linalg.norm(np.diff(points, axis=0), axis=1)


def turning_angles(points: np.ndarray) -> np.ndarray:
    """Signed angles (K-2,), radians, from edge i-1 to edge i at each interior point.

    The sign is that of ``cross(P_i - P_{i-1}, P_{i+1} - P_i)`` in pixel
    coordinates; 0 where an edge has zero length.
    """
    a = points[1:-1] - points[:-2]
    b = points[2:] - points[1:-1]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    dot = np.einsum("ij,ij->i", a, b)
    return np.arctan2(cross, dot)  # atan2(0, 0) = 0: degenerate -> no angle


def polyline_normals(points: np.ndarray) -> np.ndarray:
    """Unit normals of an open polyline at its points.

    The tangent at each point is the central difference of its neighbours
    (one-sided at the ends, :func:`numpy.gradient`); the normal is the tangent
    turned by ``[-t_y, t_x]``, the paper's perpendicular (section 3.2.2).

    Parameters
    ----------
    points : ndarray, shape (K, 2)
        Pixels (x right, y down), K >= 2.

    Returns
    -------
    ndarray, shape (K, 2)
        Unit vectors in pixels; zero rows where the tangent has no length
        (below 1e-9 pixels).
    """
    tangent = np.gradient(np.asarray(points, float), axis=0)
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.where(norm > 1e-9, tangent / np.where(norm > 1e-9, norm, 1.0), 0.0)
    return np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)


@dataclass(frozen=True)
class Reference:
    """The stored shape of a snake at its reference frame (section 3.2).

    Attributes
    ----------
    lengths : ndarray (K-1,)
        Edge lengths, pixels.
    angles : ndarray (K-2,)
        Signed turning angles, radians (see :func:`turning_angles`).
    hues : ndarray (K,)
        Hue under each point, degrees 0..360 (zeros when made without an image).
    frame : int or None
        The reference frame, for information.
    """

    lengths: np.ndarray
    angles: np.ndarray
    hues: np.ndarray
    frame: int | None = None

    @property
    def n_points(self) -> int:
        return int(self.hues.shape[0])

    @classmethod
    def from_points(cls, points, prepared=None, *, frame: int | None = None) -> "Reference":
        """The reference of ``points`` (K, 2), hues sampled from ``prepared.hue``.

        The hue is taken at the pixel containing each point (nearest pixel),
        so it is the point's own colour, not a blend across an edge.
        """
        p = check_points(points)
        if prepared is not None:
            h, w = prepared.hue.shape
            col = np.clip(np.floor(p[:, 0]).astype(int), 0, w - 1)
            row = np.clip(np.floor(p[:, 1]).astype(int), 0, h - 1)
            hues = prepared.hue[row, col].astype(float)
        else:
            hues = np.zeros(p.shape[0])
        return cls(lengths=edge_lengths(p), angles=turning_angles(p), hues=hues, frame=frame)
