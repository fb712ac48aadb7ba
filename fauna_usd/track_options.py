"""What a track is asked to do (:class:`TrackOptions`) and what it did (:class:`TrackSummary`).

Pure Python; :func:`fauna_usd.track.track` takes the one and returns the other.
The options that shape the result are recorded in solve.usda
(:meth:`TrackOptions.record`), so ``--resume`` continues with them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

__all__ = ["ROBUST_FLOOR_PX", "TrackOptions", "TrackSummary"]


#: Floor of the robust weights' noise scale, pixels (``robust_min_scale`` of
#: :class:`fauna_usd.solve.SolveOptions`): points within about this of their
#: anchors are never down-weighted. Independent of ``TrackOptions.solve_tolerance``.
ROBUST_FLOOR_PX = 0.1


@dataclass
class TrackOptions:
    """Options of one track.

    Attributes
    ----------
    frames : range or None
        Frames to track (default: the whole shot).
    snakes_only : bool
        Track the snakes with no model (no anchoring, occlusion or solve).
    resume : bool
        Continue an interrupted run from its last checkpoint.
    checkpoint_every : int
        Save solve.usda every this many frames (and at the end).
    occlusion : {"egl", "analytic", "none"}
        Visibility method: pyrender render (falls back to analytic with a
        warning when no GL context can be made), analytic only, or off.
    velocity : float
        Factor on the extrapolated frame-to-frame velocity of the solve's
        correction of the key poses in the pose prediction (0, default: hold
        the previous correction; 1: constant velocity;
        :func:`fauna_usd.prediction.predict_pose`).
    across_edges : bool
        Contour points pull their anchors mostly across their snake (point-
        to-edge fitting, :func:`fauna_usd.solve.solve_snakes`);
        False (default) gives the paper's full point-to-anchor pull.
    across_iterations : int
        Largest number of re-projections of the across-edge targets per frame.
    across_tolerance : float
        Re-projection stops when no anchor moved by more than this, pixels.
    tangent_weight : float
        Weight (0..1) of the along-snake part of a point's pull with
        ``across_edges``: 0 (default) is pure point-to-line, 1 the paper's
        full pull. Above 0, a direction no edge constrains is held weakly.
    subpixel : bool
        Refine snapped points across their snake to the sub-pixel maximum of
        the edge energy (:func:`fauna_usd.contours.snap.refine_across`).
    adjacent_occlusion : bool
        Whether a segment's parent and children may hide its anchors. False
        (default): their ellipsoids overlap at every joint by construction,
        and an outline point there is seen in the image (the edge of the
        union), so only other segments hide it; True: the plain rule of
        :mod:`fauna_usd.occlusion` (any other segment in front hides).
    solve_tolerance : float or None
        Convergence threshold of each frame's solve, pixels (default 0.01):
        its passes stop when no anchor moved by more than this on the plate.
        The robust weights' noise floor is apart from it
        (:data:`ROBUST_FLOOR_PX`). None: the solver's own defaults
        (:class:`fauna_usd.solve.SolveOptions`), which a resumed track
        recorded without ``solveTolerance`` uses.
    both_ways : bool
        Two-way track: after the forward pass, a backward pass from the last
        reset frame (key pose or user points, :func:`reset_frames`) to the
        first, blended frame by frame with weights that fall linearly from
        each reset to the next (:func:`fauna_usd.two_way.forward_weights`).
        Default True: the most accurate configuration measured (on the three
        CMU takes and the three samples, ``benchmarks/mocap_accuracy.py``),
        at about twice the time of the forward pass alone; False is the fast
        one-way track (``track --one-way``).
    backward_restarts : str
        Where the backward pass of a two-way track starts afresh from the
        forward result (:func:`fauna_usd.two_way.backward_restart_frames`):
        ``"clean"`` at the clean frames only (nothing carried is read there),
        ``"user"`` (default) also at every frame where each snake has user
        points: at least as accurate on the three samples (the CMU takes, keyed
        where their user points are, are the same either way), and it lets
        the backward pass run beside the forward one (``jobs``).
    jobs : int
        Processes of a two-way track whose backward pass restarts at
        user-point frames (``backward_restarts == "user"``): 2 tracks the
        backward pass's chunks on a second process while the forward pass
        runs (:mod:`fauna_usd.backward_pass`), 1 all in this process; the
        result is the same either way. 0 (default): the environment variable
        ``FAUNA_USD_TRACK_JOBS``, else 2 on a machine with two or more cores
        (1 for a short backward pass). Inside a Dask worker, which may not
        start processes, the chunks go to the cluster's other workers as
        tasks instead unless ``jobs`` is 1 (``fauna-usd batch``;
        :class:`fauna_usd.backward_pass.DaskChunks`).
    key_prior : float
        The key-interpolated pose as a prior in every frame's solve
        (:class:`fauna_usd.solve.KeyPrior`): each segment that points pull is
        also pulled toward its key rotation by a virtual contour point at its
        tip, so a segment whose snake says little follows the keys; the
        twist the plate does not show follows the keys. With
        ``key_prior_turn`` (default) this is a factor on the weights that
        the expected errors give (default 1); without, the tip point's weight
        in contour points. 0: no prior (the paper's solve).
    key_prior_translation : float
        Weight of the root's pull toward its key position on the plate, in
        translate points (default 1: the root's translate points decide,
        the keys only steady it; 0: none).
    key_prior_turn : float or None
        Expected error of the key interpolation, radians (default 0.25,
        about 14 degrees: key interpolation of human motion keyed once a
        second is off by tens of degrees at worst, by less near the keys).
        The keys and each segment's points are weighed by their expected
        errors (:func:`fauna_usd.solve.solve_snakes`, ``prior_turn``): the
        key's at the tip, the segment's length times this; the points',
        their measured misfit in a solve without the prior. Clean snakes
        that fit tightly then outweigh the keys, snakes whose points
        disagree with each other do not. Chosen on one CMU take (01_01:
        fixed tip weights 1, 3, 10, 30, 100 and turns 0.1, 0.25 measured)
        and the figure test shot, checked on the others
        (``benchmarks/mocap_accuracy.py``). Between the keys; beyond them
        it grows (``key_prior_beyond``), and with ``key_prior_evidence`` a
        frame's evidence can raise it. None: ``key_prior`` is a fixed tip
        weight.
    key_prior_floor : float
        With ``key_prior_turn``: the smallest misfit the points' expected
        error is measured as, pixels (default 0). The misfit is also never
        below the frame's pooled misfit (all its points together): a fit
        absorbs part of a segment's points' error (a five-point snake fits
        its segment closely) and points that slide along their contour
        together show none, so a tight fit alone does not silence the keys
        (:func:`fauna_usd.solve.solve_snakes`, ``misfit_floor``).
    key_prior_evidence : bool
        With ``key_prior_turn``: in each frame the keys' expected error is
        also at least what the frame's points show of it, pooled over its
        segments (:func:`fauna_usd.solve.key_turn_from_evidence`: how far a
        solve without the keys puts each segment's tip from its key, less
        what its points' own misfit explains), so the keys count for less
        where the evidence as a whole puts the body far from them: a pose
        held long after its only key, keys that are a poor guess; for the
        segments with points of their own (the others keep
        ``key_prior_turn``). Default False (``track --key-error-from-evidence``
        turns it on): on the six shots of ``benchmarks/mocap_accuracy.py``
        the mean track/keys ratio is 0.68 against 0.71 on position, but on
        three motions none of those shots uses it is worse on all three
        (``docs/design_notes/solve.md``).
    key_prior_beyond : bool
        With ``key_prior_turn``: before the first key and after the last, where
        the keys hold a pose, their expected error grows with the time from
        that key (:meth:`fauna_usd.prediction.KeyPoses.beyond_scales`: the
        variance ``4 a`` times ``key_prior_turn`` squared, ``a`` seconds
        away, from a quarter of a second on), so a shot keyed once follows
        its snakes rather than the held pose. Default True (the dancer sample,
        keyed at its first frame only: 71.1 -> 61.7 mm; the other five shots
        of ``benchmarks/mocap_accuracy.py`` within 0.6 mm); False
        (``track --fixed-key-error``): ``key_prior_turn`` in every frame.
    solve_from_keys : bool
        With the key prior: each frame's solve starts from the keys' joint
        rotations below the root (the root from the prediction), so a
        segment nothing turns keeps its key and the solve settles on the
        fit nearest the keys rather than the one nearest the previous
        frame's drift (``start_from_prior``). Default False (from the
        prediction): measured no better over the benchmark's six shots.
    interval_sweeps : int
        The solve over each interval between key frames
        (:mod:`fauna_usd.track_interval`): when the forward track reaches a
        key frame, the frames since the previous key are solved again from
        the same contour points, this many Gauss-Seidel sweeps, with the key
        prior weighed by what the whole interval shows: the keys' expected
        error falls toward both key frames (a Brownian bridge) and the
        forward contours' expected drift grows from the first key at the
        rate measured at the second (or the frame before it, where the
        user's points replace the tracked ones there). Needs the key prior
        with ``key_prior_turn``. 0 (default): each frame solved once in
        the forward pass, from the evidence up to it; 1 measured
        better on the CMU takes and the samples with several keys and worse
        on the clean figure shot (``docs/design_notes/track.md``).
    interval_turn : float or None
        With ``interval_sweeps``: expected change of the solve's correction
        of the keys from one frame to the next, radians; a neighbour's
        correction then counts ``(key_prior_turn / interval_turn)^2`` times
        as much as the keys (smoothness over time, solved by the sweeps).
        None (default): no smoothness term (it measured worse: the
        neighbours' corrections share the forward contours' drift).
    solve_refine : int
        After each frame's closed-form passes, at most this many
        Levenberg-Marquardt steps over all the pulled segments' turns and the
        root's plate translation at once, on the same weighted
        anchor-to-point error plus the key prior
        (:attr:`fauna_usd.solve.SolveOptions.refine_iterations`). 0: none
        (the paper's closed-form solve alone). Default 20: measured better
        with the 2026-12-18 contour defaults on the three CMU takes and on the
        dancer and quadruped samples, worse on the playground sample and on
        the clean figure shot (README, "What has been measured").
    silhouette_weight : float
        Where a frame has a matte (``fauna:matte``: ingest ``--mattes``,
        ``fauna-usd matte``), the joint refinement (``solve_refine``) also
        fits the projected model to it (:class:`fauna_usd.solve.Silhouette`):
        its union outline stays inside the matte and every sample of the
        matte's outline pulls the nearest model outline point, each sample
        (about every 4 pixels) counting this many contour points, robust
        (Huber, 2 px). Segments no snake pulls but the matte shows turn too,
        held by the key prior weighed as their samples' expected error.
        Default 1 (a matte outline sample counts as a contour point);
        0: mattes do not enter the solve. Without mattes (or with
        ``solve_refine`` 0) it changes nothing.
    solver : callable, optional
        Replaces :func:`fauna_usd.solve.solve_frame` (same signature and
        result fields), e.g. a generic least-squares fit for comparison
        (``benchmarks/samples_accuracy.py``). Not recorded for ``--resume``.
    incremental : bool
        Re-track only from the earliest frame whose inputs changed since the
        last complete track of the whole shot (:func:`fauna_usd.incremental.plan`),
        with the same result as a full track; nothing when nothing changed.
        Default False (every frame); ``fauna-usd track`` sets it unless ``--all``.
        Ignored with ``frames``, ``resume`` or ``solver``.
    window : bool
        Prepare the plate and make the flow's grey frames only in windows
        padded around the snakes (:mod:`fauna_usd.window`; default True);
        False: over the whole plate (``fauna-usd track --whole-frame``). The
        window's edge energy is normalised to its own strongest edge.
    contact_depth : bool
        After the track (both passes), a pass that sets the root's depth
        (world Z, which the orthographic plate does not show) from the foot
        contacts: leaf tips near-still and low on the plate keep their world
        Z through a contact run, the correction of the keys' depth is
        interpolated elsewhere and zero on key frames
        (:mod:`fauna_usd.contact_depth`; ``track --contact-depth``). Default
        False: measured on the benchmark's six shots (``benchmarks/mocap_accuracy.py``,
        BENCHMARKS.md) it does not help enough; the solved pose's depth
        offsets from the root to the feet are too far off.
    prefetch : bool
        Decode the next frame on a thread while the current one is tracked
        (:class:`fauna_usd.prefetch.Prefetch`; default True). Not recorded: the
        result is the same.
    """

    frames: range | None = None
    snakes_only: bool = False
    resume: bool = False
    checkpoint_every: int = 10
    occlusion: str = "egl"
    velocity: float = 0.0
    across_edges: bool = False
    across_iterations: int = 10
    across_tolerance: float = 0.01
    tangent_weight: float = 0.0
    subpixel: bool = True
    adjacent_occlusion: bool = False
    solve_tolerance: float | None = 0.01
    both_ways: bool = True
    backward_restarts: str = "user"
    jobs: int = 0
    key_prior: float = 1.0
    key_prior_translation: float = 1.0
    key_prior_turn: float | None = 0.25
    key_prior_floor: float = 0.0
    key_prior_evidence: bool = False
    key_prior_beyond: bool = True
    solve_from_keys: bool = False
    interval_sweeps: int = 0
    interval_turn: float | None = None
    solve_refine: int = 20
    silhouette_weight: float = 1.0
    solver: Callable | None = None
    incremental: bool = False
    window: bool = True
    contact_depth: bool = False
    prefetch: bool = True

    _RECORD: ClassVar[dict] = {
        "snakesOnly": "snakes_only",
        "occlusion": "occlusion",
        "velocity": "velocity",
        "acrossEdges": "across_edges",
        "acrossIterations": "across_iterations",
        "acrossTolerance": "across_tolerance",
        "tangentWeight": "tangent_weight",
        "subpixel": "subpixel",
        "adjacentOcclusion": "adjacent_occlusion",
        "solveTolerance": "solve_tolerance",
        "bothWays": "both_ways",
        "backwardRestarts": "backward_restarts",
        "keyPrior": "key_prior",
        "keyPriorTranslation": "key_prior_translation",
        "keyPriorTurn": "key_prior_turn",
        "keyPriorFloor": "key_prior_floor",
        "keyPriorEvidence": "key_prior_evidence",
        "keyPriorBeyond": "key_prior_beyond",
        "solveFromKeys": "solve_from_keys",
        "solveRefine": "solve_refine",
        "window": "window",
        "intervalSweeps": "interval_sweeps",
        "intervalTurn": "interval_turn",
        "silhouetteWeight": "silhouette_weight",
        "contactDepth": "contact_depth",
    }

    def with_record(self, record: dict) -> TrackOptions:
        """These options with the result-shaping ones of ``record`` (a resumed run's)."""
        values = {self._RECORD[k]: v for k, v in record.items() if k in self._RECORD}
        if "solveTolerance" not in record:
            values["solve_tolerance"] = None  # recorded before the option: the solver's default
        if "keyPrior" not in record:
            values["key_prior"] = 0.0  # recorded before the key prior: solved without it
        if "bothWays" not in record:
            values["both_ways"] = False  # recorded before the option: one way
        if "solveRefine" not in record:
            values["solve_refine"] = 0  # recorded before the refinement: none
        if "window" not in record:
            values["window"] = False  # recorded before the window: the whole plate
        if "intervalSweeps" not in record:
            values["interval_sweeps"] = 0  # recorded before the interval solve: one way
        if "intervalTurn" not in record:
            values["interval_turn"] = None
        if "keyPriorBeyond" not in record:
            values["key_prior_beyond"] = False  # recorded before: key_prior_turn beyond the keys too
        if "keyPriorEvidence" not in record:
            values["key_prior_evidence"] = False  # recorded before: key_prior_turn alone
        if "keyPriorFloor" not in record:
            values["key_prior_floor"] = 0.0  # recorded before the floor: none
        if "solveFromKeys" not in record:
            values["solve_from_keys"] = False  # recorded before: from the prediction
        if "backwardRestarts" not in record:
            values["backward_restarts"] = "clean"  # recorded before the option: clean frames only
        if "silhouetteWeight" not in record:
            values["silhouette_weight"] = 0.0  # recorded before the silhouette term: none
        if "contactDepth" not in record:
            values["contact_depth"] = False  # recorded before the contact pass: none
        return dataclasses.replace(self, **values)

    def record(self) -> dict:
        """The options that shape the result; a resume continues with the recorded ones
        (no solveTolerance where it is None, as in records made before it existed)."""
        rec = {k: getattr(self, name) for k, name in self._RECORD.items()}
        if self.solve_tolerance is None:
            del rec["solveTolerance"]
        if self.key_prior_turn is None:
            del rec["keyPriorTurn"]
        if self.interval_turn is None:
            del rec["intervalTurn"]
        if self.backward_restarts == "clean":
            del rec["backwardRestarts"]  # as in records made before the option (their meaning)
        if not self.silhouette_weight:
            del rec["silhouetteWeight"]  # none, as in records made before it existed
        if not self.contact_depth:
            del rec["contactDepth"]  # none, as in records made before it existed
        return rec


@dataclass
class TrackSummary:
    """What a track did: frames, residuals per frame (px), time per stage (s)."""

    frames: list = field(default_factory=list)
    mean_residual: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    wall: float = 0.0
    occlusion_method: str = ""
    resumed_from: int | None = None
    #: Frames of the backward pass of a two-way track (``TrackOptions.both_ways``).
    backward_frames: int = 0
    #: Of those, the frames tracked outside this track's thread: on a second process
    #: (``TrackOptions.jobs``) or as tasks on the Dask cluster the track runs on.
    backward_frames_elsewhere: int = 0
    #: The backward chunks tracked as tasks on the Dask cluster the track runs on, as their
    #: workers timed them (:class:`fauna_usd.batch.timings.TaskTime`, kind "backward").
    tasks_elsewhere: list = field(default_factory=list)
    #: Where an incremental track (``TrackOptions.incremental``) started and why
    #: (:class:`fauna_usd.incremental.Plan`); None when it did not compare inputs.
    plan: object = None

    @property
    def fps(self) -> float:
        return len(self.frames) / self.wall if self.wall > 0 else 0.0

    def worst(self, k: int = 5) -> list:
        """The ``k`` frames with the largest mean residual, ``[(frame, px), ...]``."""
        items = [(f, r) for f, r in self.mean_residual.items() if np.isfinite(r)]
        return sorted(items, key=lambda x: -x[1])[:k]

    def overall_residual(self) -> float:
        vals = [r for r in self.mean_residual.values() if np.isfinite(r)]
        return float(np.mean(vals)) if vals else float("nan")
