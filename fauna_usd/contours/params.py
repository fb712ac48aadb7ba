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
#: Largest force weight. Weights are relative (each snapping step is clipped to
#: ``max_step`` pixels), so a larger one only drowns the other forces; negative
#: weights would push points away from what the force seeks.
MAX_WEIGHT = 1000.0
#: Largest ``fauna:snapIterations``. A point moves at most one pixel an iteration,
#: so this crosses any plate; beyond it a typo (2000000000) would hang a track.
MAX_SNAP_ITERATIONS = 10000
#: Inclusive range of every numeric FaunaSnake setting, by SnakeParams field.
RANGES = {
    "intensity": (0.0, MAX_WEIGHT),
    "hue": (0.0, MAX_WEIGHT),
    "gravity": (0.0, MAX_WEIGHT),
    "length": (0.0, MAX_WEIGHT),
    "angle": (0.0, MAX_WEIGHT),
    "snap_iterations": (0, MAX_SNAP_ITERATIONS),
}
INSIDE_SIDES = ("auto", "left", "right")


@dataclass(frozen=True)
class SnakeParams:
    """Weights and flags of one fsnake (FaunaSnake ``fauna:*`` attributes).

    Every setting has a documented range (:data:`RANGES`, inclusive); a value
    outside it raises :class:`~fauna_usd.errors.InputError` naming the attribute.

    Parameters
    ----------
    intensity, hue, gravity : float
        External force weights (``fauna:weight:intensity|hue|gravity``), finite,
        0 .. :data:`MAX_WEIGHT`.
    gravity_direction : (float, float)
        Image pixels, x right, y down; normalised when used. Two finite
        numbers, not (0, 0) when ``gravity`` is not 0.
    length, angle : float
        Internal force weights (``fauna:weight:length|angle``), finite, 0 .. :data:`MAX_WEIGHT`.
    length_mode : {"absolute", "relative"}
        Keep absolute edge lengths or their ratios to the neighbouring edges.
    snap_iterations : int
        Maximum snapping iterations per frame, 0 .. :data:`MAX_SNAP_ITERATIONS`.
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
    side : float
        Weight of the side-appearance term (``fauna:weight:side``), 0..1:
        the intensity force's energy is multiplied, at each point's
        neighbourhood, by ``1 - side + side * match`` where ``match`` (0..1)
        says how well the two sides of the point look like what the snake
        learned at its reference frame, times the alignment of the image
        gradient with the snake's normal (:func:`fauna_usd.contours.forces.side_match`).
        1 (default; 0: the paper's intensity force, unchanged).
    search : float
        Half-width of the band searched along each point's normal for the
        subject's edge before snapping, in point spacings (the median edge
        length of the snake's reference shape; ``fauna:searchBand``, 4, 0..64;
        0: no search). Acts only with the side term (``side`` > 0 and sides
        learned): :func:`fauna_usd.contours.search.search_along_normals`.
    keep_spacing : bool
        Before snapping, slide the carried points along the snake's polyline
        back to the reference's spacing ratios (``fauna:keepSpacing``, True;
        :func:`fauna_usd.contours.search.keep_spacing`), so they do not bunch.
    side_width : float
        Width of each side strip along the normal, pixels
        (``fauna:sideWidth``); the strip starts 1 px off the point.
    side_sigma : float
        Colour tolerance of the side match (``fauna:sideSigma``), in the
        units of :func:`fauna_usd.contours.forces.colour_features` (luma
        0..1); added in quadrature to the learned spread of each side.
    flow_along : float
        With the "dense" propagation: a factor, 0..1, on the dense flow's
        weight along the snake (its forward-backward consistency against the
        anchors' predicted motion, weighed by the image's structure along the
        snake, :meth:`fauna_usd.contours.dense.DenseFlow.along_share`)
        (``fauna:flowAlong``, 1; 0: along the snake the anchors' motion
        alone, as before 2026-12-22): :func:`fauna_usd.contours.carry.carry_with_model`.
    inside_side : {"auto", "left", "right"}
        Which side of the point order is the subject (``fauna:insideSide``):
        left or right of a walk from the first point to the last as seen on
        screen (x right, y down); "right" is along :func:`polyline_normals`.
        "auto": in a track, the side toward the anchor segments' axes
        (:func:`inside_toward`) when the snake is anchored and there is a
        model, else :meth:`SideModel.learn`'s image rule.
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
    side: float = 1.0
    search: float = 4.0
    keep_spacing: bool = True
    side_width: float = 4.0
    side_sigma: float = 0.08
    inside_side: str = "auto"
    flow_along: float = 1.0

    def __post_init__(self):
        if not (np.isfinite(self.side) and 0.0 <= self.side <= 1.0):
            raise InputError(f"fauna:weight:side: got {self.side!r}, expected 0 <= weight <= 1")
        if not (np.isfinite(self.search) and 0.0 <= self.search <= 64.0):
            raise InputError(f"fauna:searchBand: got {self.search!r}, expected 0..64 point spacings")
        if not (np.isfinite(self.side_width) and 1.0 <= self.side_width <= 64.0):
            raise InputError(f"fauna:sideWidth: got {self.side_width!r}, expected 1..64 pixels")
        if not (np.isfinite(self.side_sigma) and self.side_sigma > 0):
            raise InputError(f"fauna:sideSigma: got {self.side_sigma!r}, expected > 0")
        if not (np.isfinite(self.flow_along) and 0.0 <= self.flow_along <= 1.0):
            raise InputError(f"fauna:flowAlong: got {self.flow_along!r}, expected a factor 0..1")
        if self.inside_side not in INSIDE_SIDES:
            raise InputError(f"fauna:insideSide: got {self.inside_side!r}, expected one of {INSIDE_SIDES}")
        for name in ("intensity", "hue", "gravity", "length", "angle"):
            v = getattr(self, name)
            lo, hi = RANGES[name]
            try:
                ok = bool(np.isfinite(v)) and lo <= v <= hi
            except TypeError:
                ok = False
            if not ok:
                raise InputError(
                    f"fauna:weight:{name}: got {v!r}, expected a finite number in {lo:g}..{hi:g}"
                )
        g = np.asarray(self.gravity_direction, dtype=float)
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise InputError(
                f"fauna:gravityDirection: got {self.gravity_direction!r}, expected two finite numbers"
            )
        if self.gravity != 0 and not np.any(g):
            raise InputError("fauna:gravityDirection is (0, 0) but fauna:weight:gravity is not 0")
        if self.length_mode not in LENGTH_MODES:
            raise InputError(f"fauna:lengthMode: got {self.length_mode!r}, expected one of {LENGTH_MODES}")
        if self.propagation not in PROPAGATIONS:
            raise InputError(f"fauna:propagation: got {self.propagation!r}, expected one of {PROPAGATIONS}")
        if not (np.isfinite(self.lost_threshold) and 0.0 <= self.lost_threshold <= 1.0):
            raise InputError(f"fauna:lostThreshold: got {self.lost_threshold!r}, expected a number in [0, 1]")
        lo, hi = RANGES["snap_iterations"]
        try:
            ok = int(self.snap_iterations) == self.snap_iterations and lo <= self.snap_iterations <= hi
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            raise InputError(
                f"fauna:snapIterations: got {self.snap_iterations!r}, expected an integer in {lo}..{hi}"
            )

    @property
    def gravity_unit(self) -> np.ndarray:
        """The gravity direction as a unit vector (zero when unset)."""
        g = np.asarray(self.gravity_direction, dtype=float)
        n = np.linalg.norm(g)
        return g / n if n > 0 else np.zeros(2)


def check_points(
    points, *, what: str = "points", min_points: int = 2, shape: tuple | None = None
) -> np.ndarray:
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
            raise InputError(
                f"{what}: point {i} at ({p[i, 0]:g}, {p[i, 1]:g}) is outside the "
                f"{w}x{h} plate (expected 0 <= x <= {w}, 0 <= y <= {h})"
            )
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
    norm = row_norms(tangent, keepdims=True)
    tangent = np.where(norm > 1e-9, tangent / np.where(norm > 1e-9, norm, 1.0), 0.0)
    return perpendiculars(tangent)


def row_norms(v: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """``np.linalg.norm(v, axis=1, keepdims=keepdims)`` of a float array ``(K, D)``: the same
    numbers (its own sum of squares), without its overhead (the snap's hot loop)."""
    return np.sqrt(np.add.reduce(v * v, axis=1, keepdims=keepdims))


def perpendiculars(v: np.ndarray) -> np.ndarray:
    """``[-v_y, v_x]`` of vectors ``(K, 2)``, the paper's perpendicular (section 3.2.2)."""
    out = np.empty_like(v)
    np.negative(v[:, 1], out=out[:, 0])
    out[:, 1] = v[:, 0]
    return out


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
    sides : SideModel or None
        The appearance of the snake's two sides there (None: not learned;
        the side term is then off for this snake).
    """

    lengths: np.ndarray
    angles: np.ndarray
    hues: np.ndarray
    frame: int | None = None
    sides: SideModel | None = None

    @property
    def n_points(self) -> int:
        return int(self.hues.shape[0])

    @classmethod
    def from_points(
        cls,
        points,
        prepared=None,
        *,
        frame: int | None = None,
        params: SnakeParams | None = None,
        inside: int | None = None,
    ) -> Reference:
        """The reference of ``points`` (K, 2), hues sampled from ``prepared.hue``.

        The hue is taken at the pixel containing each point (nearest pixel),
        so it is the point's own colour, not a blend across an edge. With
        ``params`` whose side weight is above 0 (and an image), the two sides
        are learned too (:meth:`SideModel.learn`; ``inside`` = +1 / -1: the
        subject along / against the normals, overrides ``params.inside_side``).
        """
        p = check_points(points)
        if prepared is not None:
            h, w = prepared.hue.shape
            col = np.clip(np.floor(p[:, 0]).astype(int), 0, w - 1)
            row = np.clip(np.floor(p[:, 1]).astype(int), 0, h - 1)
            hues = prepared.hue[row, col].astype(float)
        else:
            hues = np.zeros(p.shape[0])
        sides = None
        if prepared is not None and params is not None and params.side > 0:
            sides = SideModel.learn(
                prepared,
                p,
                width=params.side_width,
                inside=inside if inside is not None else params.inside_side,
            )
        return cls(lengths=edge_lengths(p), angles=turning_angles(p), hues=hues, frame=frame, sides=sides)


@dataclass(frozen=True)
class SideModel:
    """What the two sides of a snake looked like at its reference frame.

    Side 0 is along :func:`polyline_normals` (``[-t_y, t_x]`` of the point
    order: on screen, the right of a walk from the first point to the last),
    side 1 the other. Colours are
    :func:`fauna_usd.contours.forces.colour_features` averaged over a strip
    of ``width`` pixels starting 1 px off each point along the normal.

    Attributes
    ----------
    means : ndarray (K, 2, C)
        Mean colour of each point's two strips.
    spreads : ndarray (K, 2)
        Root-mean-square deviation of the strip's samples from its mean
        (colour units): how textured each side is.
    inside : int
        0 if the subject is on side 0 (+normal, "right"), 1 on side 1 ("left").
    width : float
        Strip width, pixels.
    """

    means: np.ndarray
    spreads: np.ndarray
    inside: int
    width: float

    @classmethod
    def learn(cls, prepared, points, *, width: float = 4.0, inside="auto") -> SideModel:
        """Learn the sides of ``points`` (K, 2) pixels in ``prepared``.

        ``inside``: "left", "right", +1 (along the normal, = "right"), -1
        (against it, = "left") or "auto". Auto
        (no model to say which side is the body): for a closed snake (first
        and last points within two point spacings) the side toward its
        centroid; else the side whose colour varies less along the snake (a
        subject's surface is usually more uniform than the clutter behind it;
        a wrong guess only makes the outside the strictly matched side).
        """
        from .forces import side_colours

        p = check_points(points)
        normals = polyline_normals(p)
        means, spreads = side_colours(prepared, p, normals, width)
        if isinstance(inside, str) and inside in ("left", "right"):
            k = 0 if inside == "right" else 1
        elif not isinstance(inside, str) and inside in (1, -1):
            k = 0 if inside == 1 else 1
        elif inside == "auto":
            spacing = float(np.median(edge_lengths(p))) if len(p) > 1 else 0.0
            if len(p) >= 4 and np.linalg.norm(p[-1] - p[0]) <= 2.0 * max(spacing, 1e-9):
                toward = np.einsum("ij,ij->i", normals, p.mean(axis=0) - p)
                k = 0 if toward.sum() >= 0 else 1
            else:
                var = [float(np.sum(np.var(means[:, j], axis=0))) for j in (0, 1)]
                k = 0 if var[0] <= var[1] else 1
        else:
            raise InputError(f"inside side: got {inside!r}, expected one of {INSIDE_SIDES}")
        return cls(means=means, spreads=spreads, inside=int(k), width=float(width))


def inside_toward(points, axis_start, axis_end) -> int:
    """The side of a snake toward its segments' projected axes: +1 along its
    :func:`polyline_normals`, -1 against them (``fauna:insideSide`` "auto" for
    an anchored snake: the model's anatomy is the subject).

    Parameters
    ----------
    points : ndarray (K, 2)
        The snake's points, pixels.
    axis_start, axis_end : ndarray (K, 2)
        Per point, the ends of its anchor segment's longitudinal axis projected
        to pixels (joint and tip).

    Returns
    -------
    int
        The sign of the summed normal components of the vectors from each
        point to the nearest place on its axis (+1 on a tie).
    """
    p = check_points(points)
    a = np.asarray(axis_start, float)
    b = np.asarray(axis_end, float)
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(dd > 1e-18, dd, 1.0), 0.0, 1.0)
    near = a + t[:, None] * d
    toward = np.einsum("ij,ij->i", polyline_normals(p), near - p).sum()
    return 1 if toward >= 0 else -1
