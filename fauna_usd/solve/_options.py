"""Tuning and output records of :func:`fauna_usd.solve.solve_frame`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

#: Valid values of :attr:`SolveOptions.robust`.
ROBUST_MODES = (None, "tukey", "huber")
#: Valid values of :attr:`SolveOptions.acceleration`.
ACCELERATIONS = ("auto", "anderson", "newton", None)


@dataclass(frozen=True)
class SolveOptions:
    """Tuning of :func:`fauna_usd.solve.solve_frame`.

    Attributes
    ----------
    tolerance : float or None
        Convergence threshold, world units: passes stop when no anchor
        moved by more than this during a pass. None (default): ``1e-6``
        times the model's size (sum of segment lengths), about 5
        micrometres for the built-in human in metres.
    max_passes : int
        Limit on passes over the hierarchy (default 100).
    robust : {"tukey", "huber", None}
        Robust point weights (default "tukey"). Each pass, the residuals
        ``|P - A^pw|`` of the points anchored to one segment give a scale
        ``sigma = 1.4826 * median`` (segments with fewer than
        ``robust_min_points`` points use the median over all points); a
        point's weight is Tukey's biweight ``(1 - (r/c)^2)^2`` (0 beyond
        ``c``) or Huber's ``min(1, c/r)``, with
        ``c = robust_k * max(sigma, robust_min_scale)``. None: all weights 1.
        The robust weight multiplies the caller's weight
        (:func:`fauna_usd.solve.robust_weights`).
    robust_k : float or None
        Cut-off in multiples of sigma; None: 4.685 (Tukey) or 1.345 (Huber),
        the usual 95 %-efficiency constants.
    robust_min_scale : float or None
        Floor of sigma, world units, so converged, noise-free points are not
        down-weighted; None: ``10 * tolerance``.
    robust_min_points : int
        Fewest points for a per-segment scale (default 4).
    joint_limits : bool
        Clamp every segment with ``hierarchy.limits_enabled`` to its
        ``limits_min`` / ``limits_max`` (Euler XYZ, degrees; default True).
    root_pivot : {"centroid", "origin"}
        Point about which the root's rotations turn while the root also
        translates. "origin": the root joint, as in the paper (3.5.2).
        "centroid" (default): the weighted centroid of the translate
        anchors. This is the same rotation about the joint followed by a
        translation parallel to the image plane, so the model's degrees of
        freedom are unchanged; the passes converge much faster (see
        ``docs/design_notes/solve.md``, "Root pivot"). Without translate
        points the root turns about its joint either way.
    acceleration : {"auto", "anderson", "newton", None}
        How the passes are sped up. Every update is still the paper's closed
        form, the solve ends on a plain pass and, when it converges, at a
        fixed point of the passes (where they have several, not always the
        one plain passes reach from the same start).
        "anderson": between passes, the pose is extrapolated from the last
        passes (Anderson acceleration on the root translation and the joint
        rotation vectors); when a pass changes the pose more than the pass
        before it did, the history is dropped and the solve goes on from
        that pass's result. "newton": after each pass, a Newton step on the
        equations the passes' fixed point satisfies; a step after which the
        next pass moves the anchors more than the one before is undone and
        the steps after it are shorter; after a second such step, and where
        no step can be solved for, the solve goes on with "anderson";
        segments clamped to a joint limit are held in the step. "auto"
        (default): "newton" where some segment's influence is "chain" or
        "distal" (points of several segments pull it), "anderson" where
        every influence is "own". None: the paper's plain passes.
    acceleration_memory : int
        Number of previous passes the extrapolation combines (default 5).
    refine_iterations : int
        After the passes, at most this many Levenberg-Marquardt steps over
        every pulled segment's 3D rotation and the root's plate translation
        at once, on the passes' weighted anchor-to-point error plus the key
        prior as residuals (``fauna_usd.solve._refine``); 0 (default): none.
        Each segment turns about world Z, in 3D where points drive
        out-of-plane updates.
    refine_twist : bool
        In the refinement, also turn segments about their own longitudinal
        axes (twist; seen only through off-axis children such as a chest's
        shoulders, the key prior holds it). Default False.
    """

    tolerance: float | None = None
    max_passes: int = 100
    robust: str | None = "tukey"
    robust_k: float | None = None
    robust_min_scale: float | None = None
    robust_min_points: int = 4
    joint_limits: bool = True
    root_pivot: str = "centroid"
    acceleration: str | None = "auto"
    acceleration_memory: int = 5
    refine_iterations: int = 0
    refine_twist: bool = False

    def __post_init__(self):
        if self.acceleration not in ACCELERATIONS:
            raise InputError(f"acceleration must be one of {ACCELERATIONS}, got {self.acceleration!r}")
        if int(self.acceleration_memory) < 1:
            raise InputError(f"acceleration_memory must be at least 1, got {self.acceleration_memory}")
        if self.root_pivot not in ("centroid", "origin"):
            raise InputError(f"root_pivot must be 'centroid' or 'origin', got {self.root_pivot!r}")
        if self.robust not in ROBUST_MODES:
            raise InputError(f"robust must be one of {ROBUST_MODES}, got {self.robust!r}")
        if self.tolerance is not None and not self.tolerance > 0:
            raise InputError(f"tolerance must be positive (world units), got {self.tolerance}")
        if int(self.refine_iterations) < 0:
            raise InputError(f"refine_iterations must be non-negative, got {self.refine_iterations}")
        if int(self.max_passes) < 1:
            raise InputError(f"max_passes must be at least 1, got {self.max_passes}")
        if self.robust_k is not None and not self.robust_k > 0:
            raise InputError(f"robust_k must be positive, got {self.robust_k}")


@dataclass
class SolveResult:
    """Output of :func:`fauna_usd.solve.solve_frame`.

    Attributes
    ----------
    rotations : ndarray, shape (N, 4)
        Solved joint rotations, quaternions (x, y, z, w), each segment in its
        parent's frame (the root in the world's), on the same hemisphere as
        the initial rotations.
    root_translation : ndarray, shape (3,)
        Solved root translation (added to the root's rest offset), world units.
    residuals : ndarray, shape (P,)
        Per point, distance on the plate between the target and its
        projected anchor (world anchors moved by the world motion), world
        units; computed for every point, pulling or not.
    weights : ndarray, shape (P,)
        Effective weights of the last pass (caller weight times robust
        weight); world points: from the final residuals.
    passes : int
        Passes over the hierarchy done.
    converged : bool
        Whether the last pass moved no model anchor by more than the tolerance.
    world_translation : ndarray, shape (2,) or None
        Motion of the world segment (X, Y world units), None without world points.
    world_rotation : float or None
        Its rotation about world Z at the plate origin, radians. A world
        anchor ``a`` is seen at ``R(world_rotation) a + world_translation``;
        the camera moves by the inverse.
    """

    rotations: np.ndarray
    root_translation: np.ndarray
    residuals: np.ndarray
    weights: np.ndarray
    passes: int
    converged: bool
    world_translation: np.ndarray | None = None
    world_rotation: float | None = None


@dataclass(frozen=True)
class KeyPrior:
    """The key-interpolated pose as a prior of :func:`fauna_usd.solve.solve_frame` (paper 3.3).

    Each segment that contour points pull is also pulled toward the pose the
    keys give it *under its current parent*: a virtual contour point at the
    segment's tip (its joint plus its longitudinal axis times its length)
    whose target is where the tip would be on the plate with the key's local
    rotation. It enters the closed-form updates like any point (3.5.2 with
    the ``r^2`` weight of its projected distance from the joint, 3.5.3 where
    the segment turns out of plane), so its share of an update is
    ``weight L^2 / (weight L^2 + sum_i w_i r_i^2)``: it falls as the
    segment's evidence (the number of its visible, confident points and
    their spread along it) rises, and a segment with little evidence follows
    the keys. The twist the image does not show follows the keys: the
    returned pose gives every segment the key's local rotation turned by the
    shortest turn onto its solved axis (no twist added about it, however far
    the axis moved). The side of the plate and the root's depth are the
    initial pose's (the tracker's prediction, from the keys).

    Attributes
    ----------
    rotations : ndarray, shape (N, 4)
        Key-interpolated local joint rotations (x, y, z, w).
    root_translation : ndarray, shape (3,)
        Key-interpolated root translation (relative to the root's rest
        offset), world units.
    weight : float or ndarray, shape (N,)
        Weight of each segment's virtual tip point, in contour points at
        the tip (a point's caller weight is 1); 0: no prior on the segment.
    translation_weight : float
        Weight of the virtual translate point that pulls the root joint
        toward its key position on the plate (3.5.1), in translate points;
        0: none.
    """

    rotations: np.ndarray
    root_translation: np.ndarray
    weight: float | np.ndarray = 1.0
    translation_weight: float = 1.0

    def __post_init__(self):
        w = np.asarray(self.weight, dtype=float)
        if np.any(w < 0) or not np.all(np.isfinite(w)):
            raise InputError(f"KeyPrior weight must be finite and non-negative, got {self.weight}")
        t = float(self.translation_weight)
        if not (t >= 0 and np.isfinite(t)):
            raise InputError(
                f"KeyPrior translation_weight must be finite and non-negative, got {self.translation_weight}"
            )
