"""Records of one tracked frame, passed between the tracker and solve.usda.

Pure numpy: :mod:`fauna_usd.track` builds them, :mod:`fauna_usd.stage.solve_io`
writes and reads them. Pixels are image pixels (x right, y down, origin at the
top-left corner of the top-left pixel); world units and axes are those of
:mod:`fauna_usd.projection` (X right, Y up, Z toward the viewer).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["FrameResult", "SnakeResult", "WorldMotion", "as_stored"]


def as_stored(a) -> np.ndarray:
    """``a`` rounded to what USD stores (float32) and returned as float64.

    The tracker keeps its state at this precision, so a run resumed from
    solve.usda sees exactly the state an uninterrupted run had.
    """
    return np.asarray(a, dtype=np.float32).astype(float)


@dataclass
class SnakeResult:
    """One snake's result at one frame.

    Attributes
    ----------
    points : ndarray, shape (K, 2)
        Tracked contour points, pixels.
    visible : ndarray of bool, shape (K,), or None
        Whether each point's anchor is seen (not hidden by the model); None
        where the snake has no anchors at the frame (or no model is tracked).
    residual : ndarray, shape (K,), or None
        Distance of each point from its solved anchor, pixels (across the
        snake with across-edge fitting); None where nothing was solved.
    confidence : ndarray, shape (K,), or None
        Confidence of each point, 0..1 (:mod:`fauna_usd.contours.confidence`);
        None where not recorded.
    lost : ndarray of bool, shape (K,), or None
        Whether each point is lost (confidence below the snake's
        ``fauna:lostThreshold``; it pulled nothing in the solve).
    """

    points: np.ndarray
    visible: np.ndarray | None = None
    residual: np.ndarray | None = None
    confidence: np.ndarray | None = None
    lost: np.ndarray | None = None


@dataclass
class WorldMotion:
    """The world segment's motion at one frame (paper section 3.6).

    Attributes
    ----------
    translation : ndarray, shape (2,)
        World units, in the plate plane (X, Y).
    rotation : float
        Radians about world Z, counter-clockwise seen from the viewer.
    """

    translation: np.ndarray
    rotation: float


@dataclass
class FrameResult:
    """Everything the tracker authors at one frame.

    Attributes
    ----------
    snakes : dict of str to SnakeResult
        The snakes tracked at the frame, by name.
    rotations : ndarray, shape (N, 4), or None
        Solved local joint rotations, quaternions (x, y, z, w), one per
        segment in hierarchy order; None in a snakes-only track.
    root_translate : ndarray, shape (3,), or None
        The root segment's ``xformOp:translate``: world position of the root
        joint (the solved root translation plus the root's rest offset).
    world : WorldMotion or None
        The world segment's motion, where world-anchored points were solved.
    anchors_world : dict of str to ndarray, shape (K, 3)
        World positions of each anchored snake's anchors at the solved pose
        (empty when read back from solve.usda).
    mean_residual : float or None
        Mean residual of the visible points, pixels.
    """

    snakes: dict = field(default_factory=dict)
    rotations: np.ndarray | None = None
    root_translate: np.ndarray | None = None
    world: WorldMotion | None = None
    anchors_world: dict = field(default_factory=dict)
    mean_residual: float | None = None
