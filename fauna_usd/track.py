"""The tracker: one time code after another, the whole method of the paper.

Per frame: read the plate (OpenImageIO), prepare it (OpenCV), carry every
snake over (user points win; else copy / interpolate / extrapolate /
optical flow), predict the pose (key poses and the previous solve), find
which anchors the anatomy hides (pyrender colour IDs), snap the contour
points (forces), solve the pose (closed-form repositioning, root to
leaves), and author the frame's results to solve.usda. Frames stream: only
the last two frames of state are kept. Progress is checkpointed every N
frames with atomic saves, so ``--resume`` continues a killed run and ends
with the same result as an uninterrupted one.

A two-way track (``TrackOptions.both_ways``) then runs the same steps with
the frame order reversed, from the last key or user-point frame back to the
first frame, keeping its results in memory, and blends them into solve.usda
frame by frame (:func:`forward_weights`). A run killed during the backward
pass resumes it from the start of that pass.

This is the only module that sequences the rooms; it holds no algorithm.
"""
from __future__ import annotations

import math
import time
import warnings
import dataclasses
from dataclasses import dataclass, field

import numpy as np

from . import rotations as rot
from .errors import InputError, StageError
from .kinematics import forward_kinematics, interpolate_pose, to_world


#: Floor of the robust weights' noise scale, pixels (``robust_min_scale`` of
#: :class:`fauna_usd.solve.SolveOptions`): points within about this of their
#: anchors are never down-weighted, so converged, clean snakes keep full weight.
#: A tenth of a pixel, below what contour points are found to; fixed, so the
#: solve tolerance does not change which points count as outliers.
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
        the previous correction; 1: constant velocity). Constant velocity
        helps smooth motion (the figure-1 test shot) and hurts where the
        solve is noisy (the dancer sample: 25 against 166 mm over 40 frames).
    across_edges : bool
        Contour points pull their anchors mostly across their snake (point-
        to-edge fitting, see ``_State._solve``); False (default) gives the
        paper's full point-to-anchor pull. Across-edge fitting wins where
        snakes wrap the free ends of segments (the figure-1 test shot: joint
        angle errors 0.2-1.0 degrees mean against 0.5-1.5 with the full pull)
        and loses where short snakes run along one side of thin segments (the
        dancer sample), where it also costs five times the solve time.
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
        Contour points are found to a few tenths of a pixel, so passes below
        a hundredth of one change nothing a user sees. The robust weights'
        noise floor is set apart from it (:data:`ROBUST_FLOOR_PX`). None: the
        solver's own defaults (:class:`fauna_usd.solve.SolveOptions`: 1e-6 of
        the model's size), what tracks recorded before this option existed
        resume with.
    both_ways : bool
        Two-way track: after the forward pass, a backward pass from the last
        reset frame (key pose or user points, :func:`reset_frames`) to the
        first, blended frame by frame with weights that fall linearly from
        each reset to the next (:func:`forward_weights`), so neither pass's
        drift reaches the far end of an interval. Costs a second pass.
        Default False.
    solver : callable, optional
        Replaces :func:`fauna_usd.solve.solve_frame` (same signature and
        result fields), e.g. a generic least-squares fit for comparison
        (``benchmarks/samples_accuracy.py``). Not recorded for ``--resume``.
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
    both_ways: bool = False
    solver: object = None

    _RECORD = {"snakesOnly": "snakes_only", "occlusion": "occlusion", "velocity": "velocity",
               "acrossEdges": "across_edges", "acrossIterations": "across_iterations",
               "acrossTolerance": "across_tolerance", "tangentWeight": "tangent_weight",
               "subpixel": "subpixel", "adjacentOcclusion": "adjacent_occlusion",
               "solveTolerance": "solve_tolerance", "bothWays": "both_ways"}

    def with_record(self, record: dict) -> "TrackOptions":
        """These options with the result-shaping ones of ``record`` (a resumed run's)."""
        import dataclasses

        values = {self._RECORD[k]: v for k, v in record.items() if k in self._RECORD}
        if "solveTolerance" not in record:
            values["solve_tolerance"] = None  # recorded before the option: the solver's default
        return dataclasses.replace(self, **values)

    def record(self) -> dict:
        """The options that shape the result; a resume continues with the recorded ones
        (no solveTolerance where it is None, as in records made before it existed)."""
        rec = {"snakesOnly": self.snakes_only, "occlusion": self.occlusion,
               "velocity": self.velocity, "acrossEdges": self.across_edges,
               "acrossIterations": self.across_iterations,
               "acrossTolerance": self.across_tolerance, "tangentWeight": self.tangent_weight,
               "subpixel": self.subpixel, "adjacentOcclusion": self.adjacent_occlusion,
               "solveTolerance": self.solve_tolerance, "bothWays": self.both_ways}
        if self.solve_tolerance is None:
            del rec["solveTolerance"]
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


class _Timer:
    def __init__(self, table: dict):
        self.table = table

    def __call__(self, name: str):
        timer = self

        class _Ctx:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                timer.table[name] = timer.table.get(name, 0.0) + time.perf_counter() - self.t0

        return _Ctx()


def _f32(a: np.ndarray) -> np.ndarray:
    """Round to what USD stores (float32), so a resumed run sees the same state."""
    return np.asarray(a, dtype=np.float32).astype(float)


def track(shot, options: TrackOptions | None = None, progress=None) -> TrackSummary:
    """Track ``shot`` and author the results to its solve.usda.

    Parameters
    ----------
    shot : fauna_usd.stage.shot.Shot
    options : TrackOptions
    progress : callable, optional
        ``progress(done, total, extra)`` after each frame.

    Returns
    -------
    TrackSummary
    """
    from .stage.solve_io import SolveWriter, read_progress
    from .stage.track_inputs import read_track_inputs

    options = options or TrackOptions()
    if options.checkpoint_every < 1:
        raise InputError(f"--checkpoint-every must be at least 1, got {options.checkpoint_every}")
    if options.occlusion not in ("egl", "analytic", "none"):
        raise InputError(f"occlusion {options.occlusion!r}: expected egl, analytic or none")
    summary = TrackSummary()
    frames = options.frames or shot.frames
    for f in (frames.start, frames.stop - 1):
        shot.check_frame(f)
    start = frames.start
    if options.resume:
        prog = read_progress(shot)
        if prog is None:
            raise StageError(f"{shot.layer('solve').realPath}: no interrupted track to resume")
        options = options.with_record(dict(prog.get("options", {})))
        frames = range(int(prog["first"]), int(prog["last"]) + 1)
        start = int(prog["lastFrame"]) + 1
        summary.resumed_from = start
    tol = options.solve_tolerance
    if tol is not None and not (math.isfinite(tol) and tol > 0):
        where = ("the interrupted track's recorded solveTolerance" if options.resume
                 else "--solve-tolerance")
        raise InputError(f"{where} must be a positive number of pixels, got {tol}")
    inputs = read_track_inputs(shot, model=not options.snakes_only)
    if not inputs.snakes:
        raise StageError(f"{shot.root_path}: the shot has no snakes to track "
                         "(add one with fauna-usd snake add)")
    writer = SolveWriter(shot, [s.name for s in inputs.snakes], snakes_only=options.snakes_only)
    two_way = options.both_ways and not options.snakes_only
    if options.resume:
        if start > frames.stop - 1 and (prog.get("complete", True) or not two_way):
            return summary
    elif options.frames is None:
        writer.clear()
    else:
        writer.clear(frames)
    writer.make_specs()

    todo = range(start, frames.stop)
    # Resets of the whole shot weigh the passes (a sub-range's forward pass carries on from
    # the solve before it); the backward pass starts at the last reset inside the range.
    resets = reset_frames(inputs, shot.frames) if two_way else np.zeros(0, int)
    inside = resets[(resets >= frames.start) & (resets < frames.stop)]
    back = range(int(inside[-1]) - 1, frames.start - 1, -1) if len(inside) else range(0)
    if two_way and not len(back):
        warnings.warn(f"--both-ways: no key-pose or user-point frame after frame {frames.start} "
                      f"in {frames.start}..{frames.stop - 1}; nothing to track backward",
                      stacklevel=2)
    total = len(todo) + len(back)
    t_wall = time.perf_counter()
    state = _State(inputs, shot, options, writer, summary)
    try:
        state.restore(start)
        for k, f in enumerate(todo):
            state.step(f)
            done_all = f == frames.stop - 1
            if (k + 1) % options.checkpoint_every == 0 or done_all:
                with state.timer("author"):
                    writer.checkpoint(first=frames.start, last=frames.stop - 1, done=f,
                                      options=options.record(),
                                      complete=False if two_way else None)
            if progress:
                r = summary.mean_residual.get(f)
                progress(k + 1, total, "" if r is None else f"residual {r:5.2f}px")
    finally:
        state.close()
    if two_way:
        _track_backward(shot, inputs, options, writer, summary, frames, resets, back,
                        progress=None if progress is None else
                        (lambda k: progress(len(todo) + k, total, "backward")))
        with _Timer(summary.timings)("author"):
            writer.checkpoint(first=frames.start, last=frames.stop - 1, done=frames.stop - 1,
                              options=options.record(), complete=True)
    summary.wall = time.perf_counter() - t_wall
    return summary


def reset_frames(inputs, frames: range) -> np.ndarray:
    """Frames in ``frames`` where the user gave the track fresh information.

    Key poses (of any segment, or the root translation) and user points (of
    any snake): the frames a forward or backward pass starts afresh from.
    Sorted, unique, int.
    """
    fs = set()
    for kt, _ in inputs.rotation_keys.values():
        fs.update(int(t) for t in np.asarray(kt).reshape(-1))
    if inputs.translation_keys is not None:
        fs.update(int(t) for t in np.asarray(inputs.translation_keys[0]).reshape(-1))
    for s in inputs.snakes:
        fs.update(int(u) for u in s.user)
    return np.array(sorted(f for f in fs if frames.start <= f < frames.stop), dtype=int)


def forward_weights(frames: np.ndarray, resets: np.ndarray) -> np.ndarray:
    """Weight of the forward pass per frame in a two-way track (the backward pass: ``1 - w``).

    Each pass drifts from the last frame where it started afresh (a reset
    frame, :func:`reset_frames`): the forward pass from the latest reset at or
    before ``f`` (``a = f - r0``), the backward pass from the earliest at or
    after it (``b = r1 - f``). The weight of the forward pass is
    ``b / (a + b)``: 1 at a reset frame, falling linearly to 0 at the next
    one; 1 after the last reset (no backward pass there) and 0 before the first.

    Parameters
    ----------
    frames : ndarray of int, shape (F,)
    resets : ndarray of int, shape (R,), sorted

    Returns
    -------
    ndarray, shape (F,), values in [0, 1]
    """
    frames = np.asarray(frames, dtype=int)
    resets = np.asarray(resets, dtype=int)
    if len(resets) == 0:
        return np.ones(len(frames))
    i = np.searchsorted(resets, frames, side="right")          # resets[i - 1] <= f < resets[i]
    a = np.where(i > 0, frames - resets[np.maximum(i - 1, 0)], np.inf)
    j = np.searchsorted(resets, frames, side="left")           # resets[j] >= f
    b = np.where(j < len(resets), resets[np.minimum(j, len(resets) - 1)] - frames, np.inf)
    w = np.ones(len(frames))
    both = np.isfinite(a) & np.isfinite(b) & (a + b > 0)
    w[both] = b[both] / (a[both] + b[both])
    w[np.isinf(a) & np.isfinite(b)] = 0.0
    return w


class _Collector:
    """Stands in for the :class:`SolveWriter` in the backward pass: keeps each frame's results."""

    def __init__(self):
        self.frames = {}

    def write_frame(self, frame: int, **results) -> None:
        self.frames[int(frame)] = results


def _track_backward(shot, inputs, options, writer, summary, frames, resets, back, progress):
    """The backward pass of a two-way track, blended into solve.usda (``TrackOptions.both_ways``).

    The pass starts from the forward result at the last reset frame and runs
    to the first frame with the frame order reversed (flow from the next
    frame, the pose predicted from the next frame's correction, the snakes
    carried from the later user points, pulling with the anchors and the
    reference shape of the next anchor and reference frame, where those
    points came from). Each frame's pose, world motion
    and snake points are then the weighted mean of both passes
    (:func:`forward_weights`; rotations by normalised linear interpolation of
    quaternions on one hemisphere), with residuals measured again against the
    blended pose (across the snake with ``across_edges``, as the solve
    measures them); visibility is the dominant pass's.
    """
    if not len(back):
        return
    part = TrackSummary(timings=summary.timings)
    collector = _Collector()
    state = _State(inputs, shot, options, collector, part, direction=-1)
    try:
        state.restore_after(int(back.start) + 1, writer, frames.stop - 1)
        for k, f in enumerate(back):
            state.step(f)
            summary.backward_frames += 1
            if progress:
                progress(k + 1)
    finally:
        state.close()
    fr = np.array(sorted(collector.frames), dtype=int)
    weights = dict(zip(fr.tolist(), forward_weights(fr, resets)))
    h = inputs.model.hierarchy
    with _Timer(summary.timings)("author"):
        for f in fr:
            w = float(weights[int(f)])
            fwd, bwd = writer.read_frame(int(f)), collector.frames[int(f)]
            if fwd is None or w >= 1.0:
                continue
            if "rotations" not in bwd:
                continue
            q_f, q_b = fwd["rotations"], np.asarray(bwd["rotations"], float)
            q_b = np.where(np.sum(q_f * q_b, axis=1, keepdims=True) < 0, -q_b, q_b)
            rots = rot.normalize(w * q_f + (1.0 - w) * q_b)
            root = w * fwd["root_translate"] + (1.0 - w) * np.asarray(bwd["root_translate"], float)
            world = fwd["world"]
            if world is not None and bwd.get("world") is not None:
                turn = float(bwd["world"][1]) - world[1]
                turn = (turn + np.pi) % (2.0 * np.pi) - np.pi      # the shorter way round
                world = (w * world[0] + (1.0 - w) * np.asarray(bwd["world"][0], float),
                         world[1] + (1.0 - w) * turn)
            wr, wp = forward_kinematics(h, rots, root - h.rest_offsets[0])
            snakes, anchors_world, res_all = {}, {}, []
            for name, (p_f, v_f, _) in fwd["snakes"].items():
                got = bwd["snakes"].get(name)
                if got is None or len(got[0]) != len(p_f):
                    pts, vis = p_f, v_f          # only the forward pass tracked it here
                else:
                    pts = w * p_f + (1.0 - w) * np.asarray(got[0], float)
                    vis = v_f if w >= 0.5 else got[1]
                res = None
                a = inputs.snake(name).anchors_at(int(f))
                if a is not None and len(a[0]) == len(pts):
                    aw = state._anchor_world(wr, wp, *a)
                    anchors_world[name] = aw
                    diff = pts - state.plane.world_to_pixels(aw)
                    if options.across_edges:   # the across-edge residual, as the solve reports it
                        res = np.abs(np.sum(diff * _polyline_normals(pts), axis=1))
                    else:
                        res = np.linalg.norm(diff, axis=1)
                    if world is not None:   # world anchors are seen moved by the world motion
                        body = np.asarray(a[0]) >= 0
                        c, s_ = np.cos(world[1]), np.sin(world[1])
                        xy = aw[~body, :2]
                        seen = np.column_stack([c * xy[:, 0] - s_ * xy[:, 1],
                                                s_ * xy[:, 0] + c * xy[:, 1]]) + world[0]
                        res[~body] = np.linalg.norm(state.plane.world_to_pixels(seen) - pts[~body],
                                                    axis=1)
                    res_all.append(res if vis is None else res[np.asarray(vis, bool)])
                snakes[name] = (pts, vis, res)
            mean_res = float(np.concatenate(res_all).mean()) if res_all and \
                sum(len(r) for r in res_all) else None
            writer.write_frame(int(f), rotations=_f32(rots), root_translate=root, world=world,
                               snakes=snakes, anchors_world=anchors_world, mean_residual=mean_res)
            if mean_res is not None:
                summary.mean_residual[int(f)] = mean_res


class _State:
    """What carries from one frame to the next (bounded: the last two frames)."""

    def __init__(self, inputs, shot, options, writer, summary, direction: int = 1):
        #: +1: frames in increasing order (the track); -1: the backward pass of
        #: ``TrackOptions.both_ways`` ("previous" is then the next frame).
        self.direction = int(direction)
        self.inputs = inputs
        self.shot = shot
        self.options = options
        self.writer = writer
        self.summary = summary
        self.timer = _Timer(summary.timings)
        self.plane = shot.plane
        #: The solver's options with the tolerance and robust floor in world units.
        self.solve_options = inputs.solve_options
        if self.solve_options is not None and options.solve_tolerance is not None:
            upp = self.plane.units_per_pixel
            self.solve_options = dataclasses.replace(
                self.solve_options, tolerance=options.solve_tolerance * upp,
                robust_min_scale=ROBUST_FLOOR_PX * upp)
        self.tracked = {s.name: {} for s in inputs.snakes}
        self.prev_grey = None
        self.prev_frame = None
        self.prev_pose = None  # (root translation (3,), rotations (N, 4)) at prev_frame
        self.prev2_pose = None  # the same at prev_frame - 1
        #: Factor on the extrapolated velocity of the solve's correction (0: none).
        self.velocity = options.velocity
        self.references = {}
        self.visibility = None
        if not options.snakes_only and options.occlusion != "none" and inputs.anchored_any:
            from .occlusion import make_visibility

            self.visibility = make_visibility(inputs.model, self.plane, prefer=options.occlusion,
                                              adjacent_occlude=options.adjacent_occlusion)
            summary.occlusion_method = self.visibility.method
        else:
            summary.occlusion_method = "none"

    def close(self):
        if self.visibility is not None:
            self.visibility.close()

    # -- resume ------------------------------------------------------------
    def restore(self, start: int) -> None:
        """Load the state a run would have had after frame ``start - 1``."""
        f = start - 1
        if f < self.shot.frames.start:
            return
        from .stage.track_inputs import read_solved_frame

        solved = read_solved_frame(self.shot, self.inputs, f)
        got_any = False
        for name, pts in solved.points.items():
            if pts is not None:
                self.tracked[name][f] = pts
                got_any = True
            before = solved.points_before.get(name)
            if before is not None:
                self.tracked[name][f - 1] = before
        if solved.pose is not None:
            self.prev_pose = solved.pose
            self.prev2_pose = read_solved_frame(self.shot, self.inputs, f - 1).pose
        if got_any or solved.pose is not None:
            from .prep import prepare

            self.prev_grey = prepare(self.shot.read_frame(f), self.inputs.prep).grey_u8
            self.prev_frame = f

    def restore_after(self, f: int, writer, last: int) -> None:
        """Start the backward pass after frame ``f`` from the forward results written there
        (``last``: the last frame of the track; later frames are not this track's)."""
        from .prep import prepare

        got = writer.read_frame(f)
        if got is None:
            return
        h = self.inputs.model.hierarchy
        self.prev_pose = (got["root_translate"] - h.rest_offsets[0], got["rotations"])
        keyed = self._pins(f) is not None   # the forward pass wrote the keyed pose there
        wr, wp = forward_kinematics(h, self.prev_pose[1], self.prev_pose[0])
        for name, (pts, _, _) in got["snakes"].items():
            snake = self.inputs.snake(name)
            a = snake.anchors_at(f, later=True)
            if keyed and f not in snake.user and a is not None and len(a[0]) == len(pts):
                # A key frame the snake has no user points in: its points start where the
                # keyed pose puts its anchors (P = A, as in an anchor frame), not where the
                # forward pass's contour has drifted to by then.
                pts = np.clip(self.plane.world_to_pixels(self._anchor_world(wr, wp, *a)),
                              0.0, [self.plane.width, self.plane.height])
            self.tracked[name][f] = pts
        nxt = writer.read_frame(f + 1) if f + 1 <= last else None
        self.prev2_pose = None if nxt is None else (nxt["root_translate"] - h.rest_offsets[0],
                                                    nxt["rotations"])
        self.prev_grey = prepare(self.shot.read_frame(f), self.inputs.prep).grey_u8
        self.prev_frame = f

    # -- one frame -----------------------------------------------------------
    def _key_pose(self, f: int):
        inp = self.inputs
        h = inp.model.hierarchy
        t, r = interpolate_pose(h, inp.rotation_keys, inp.translation_keys, [f])
        return t[0] - h.rest_offsets[0], r[0]

    def predict(self, f: int):
        """Predicted pose at ``f`` from the keys and the previous solves.

        The solve's correction of the key pose, ``c = key^-1 * solve`` per
        joint (and ``solve - key`` for the root translation), is carried
        from the previous frame to ``f`` and extrapolated with its velocity
        over the last two frames (times ``velocity``): so a shot keyed once
        follows its own motion, and longitudinal and out-of-plane turns come
        from the keys as section 3.3 wants. Segments keyed exactly at ``f``
        take their key.
        """
        inp = self.inputs
        key_t, key_r = self._key_pose(f)
        d = self.direction
        if self.prev_pose is None or self.prev_frame != f - d:
            return key_t, key_r
        k1_t, k1_r = self._key_pose(f - d)
        p1_t, p1_r = self.prev_pose
        c1_r = rot.multiply(rot.conjugate(k1_r), p1_r)
        c1_t = p1_t - k1_t
        c_r, c_t = c1_r, c1_t
        if self.prev2_pose is not None and self.velocity > 0:
            k2_t, k2_r = self._key_pose(f - 2 * d)
            p2_t, p2_r = self.prev2_pose
            c2_r = rot.multiply(rot.conjugate(k2_r), p2_r)
            vel = rot.to_rotvec(rot.multiply(rot.conjugate(c2_r), c1_r)) * self.velocity
            c_r = rot.multiply(c1_r, rot.from_rotvec(vel))
            c_t = c1_t + self.velocity * (c1_t - (p2_t - k2_t))
        pred_r = rot.normalize(rot.multiply(key_r, c_r))
        pred_t = key_t + c_t
        for i, (kt, kq) in inp.rotation_keys.items():
            if np.any(np.asarray(kt) == f):
                pred_r[i] = key_r[i]
        if inp.translation_keys is not None and np.any(np.asarray(inp.translation_keys[0]) == f):
            pred_t = key_t
        return pred_t, pred_r

    def step(self, f: int) -> None:
        from .contours import snap_frame
        from .contours.snap import refine_across
        from .contours.propagate import initial_points
        from .prep import prepare

        inp = self.inputs
        tm = self.timer
        d = self.direction
        with tm("decode"):
            rgb = self.shot.read_frame(f)
        with tm("prepare"):
            prepared = prepare(rgb, inp.prep)
            grey = prepared.grey_u8
        pose = pred_frames = prev_frames = None
        if not self.options.snakes_only:
            pose = self.predict(f)
            h = inp.model.hierarchy
            pred_frames = forward_kinematics(h, pose[1], pose[0])
            if self.prev_pose is not None and self.prev_frame == f - d:
                prev_frames = forward_kinematics(h, self.prev_pose[1], self.prev_pose[0])
        # Carry the snakes over.
        active, starts, sources = [], [], []
        with tm("propagate"):
            for s in inp.snakes:
                if not s.enabled_at(f):
                    continue
                prev_ok = self.prev_frame == f - d
                if d > 0:
                    pts, source = initial_points(
                        f, s.params.propagation, tracked=self.tracked[s.name], user=s.user,
                        rigid=s.params.rigid, prev_grey=self.prev_grey if prev_ok else None,
                        cur_grey=grey)
                elif not any(u <= f for u in s.user):
                    continue      # the forward track has no points here either
                else:             # time mirrored: "earlier" frames are the later ones
                    pts, source = initial_points(
                        -f, s.params.propagation,
                        tracked={-k: v for k, v in self.tracked[s.name].items()},
                        user={-k: v for k, v in s.user.items()}, rigid=s.params.rigid,
                        prev_grey=self.prev_grey if prev_ok else None, cur_grey=grey)
                if pts is None:
                    continue
                carried = self._carry_with_model(s, f, prev_frames, pred_frames,
                                                 pts if source == "flow" else None)
                if carried is not None:
                    pts, source = carried, "model"
                active.append(s)
                # Propagation (flow) may carry points off the plate: keep them on it.
                starts.append(np.clip(np.asarray(pts, float), 0.0, [self.plane.width, self.plane.height]))
                sources.append(source)
        # Occlusion at the predicted pose.
        anchors = {}
        if pose is not None:
            wr, wp = pred_frames
            for s, pts in zip(active, starts):
                a = s.anchors_at(f, later=self.direction < 0)
                if a is not None and len(a[0]) == len(pts):
                    anchors[s.name] = a
            if anchors and self.visibility is not None:
                with tm("occlusion"):
                    segs = np.concatenate([anchors[n][0] for n in anchors])
                    aw = self._anchor_world(wr, wp, segs, np.concatenate([anchors[n][1] for n in anchors]))
                    vis_all = self.visibility.visibility(wr, wp, segs, aw)
                vis, k = {}, 0
                for n in anchors:
                    m = len(anchors[n][0])
                    vis[n] = vis_all[k:k + m]
                    k += m
            else:
                vis = {n: np.ones(len(anchors[n][0]), bool) for n in anchors}
        else:
            vis = {}
        # Snap (user points are kept as placed).
        with tm("snap"):
            idx = [i for i, src in enumerate(sources) if src != "user"]
            if idx:
                refs = [self._reference(active[i], f, prepared) for i in idx]
                masks = [vis.get(active[i].name) for i in idx]
                snapped = snap_frame([starts[i] for i in idx], prepared,
                                     [active[i].params for i in idx], refs, masks)
                if self.options.subpixel:
                    snapped = refine_across(snapped, prepared.energy, masks)
                for i, p in zip(idx, snapped):
                    starts[i] = p
            else:
                for s in active:
                    self._reference(s, f, prepared)
        points = {s.name: _f32(p) for s, p in zip(active, starts)}
        # Solve.
        residual_px = {}
        world = None
        mean_res = None
        if pose is not None:
            with tm("solve"):
                pose, residual_px, world = self._solve(pose, anchors, points, vis,
                                                       pins=self._pins(f))
            if residual_px:
                allv = np.concatenate([residual_px[n][vis[n]] for n in residual_px])
                mean_res = float(allv.mean()) if len(allv) else float("nan")
                self.summary.mean_residual[f] = mean_res
        # Author.
        with tm("author"):
            out = {s.name: (points[s.name], vis.get(s.name), residual_px.get(s.name)) for s in active}
            anchors_world = {}
            kwargs = {}
            if pose is not None:
                t, r = pose
                r = _f32(rot.normalize(r))
                root_translate = t + inp.model.hierarchy.rest_offsets[0]
                kwargs = dict(rotations=r, root_translate=root_translate, world=world,
                              mean_residual=mean_res)
                wr, wp = forward_kinematics(inp.model.hierarchy, r, t)
                for n, (segs, local) in anchors.items():
                    anchors_world[n] = self._anchor_world(wr, wp, segs, local)
                self.prev2_pose = self.prev_pose if self.prev_frame == f - d else None
                self.prev_pose = (np.asarray(root_translate, float) - inp.model.hierarchy.rest_offsets[0], r)
            self.writer.write_frame(f, snakes=out, anchors_world=anchors_world, **kwargs)
        # Keep the last two frames only.
        for s in inp.snakes:
            tr = self.tracked[s.name]
            if s.name in points:
                tr[f] = points[s.name]
            for old in [k for k in tr if (k - f) * d < -1]:
                del tr[old]
        self.prev_grey = grey
        self.prev_frame = f
        self.summary.frames.append(f)

    def _carry_with_model(self, snake, f: int, prev_frames, pred_frames, flow_points):
        """Points of ``snake`` at ``f`` for the propagation "model".

        Optical flow is reliable only across an edge (the aperture problem):
        along a smooth edge it lets points slide. So each point takes the
        flow's motion along the snake's normal there and its anchor's image
        motion (previous solve -> predicted pose) along the snake's tangent.
        None when the snake does not use "model", has user points at ``f``,
        or lacks anchors or a previous solve (flow is used alone then).

        Parameters
        ----------
        prev_frames, pred_frames : tuple or None
            ``(world_rot, world_pos)`` of the solve at ``f - 1`` and of the
            predicted pose at ``f`` (computed once per frame by the caller).
        flow_points : ndarray (K, 2) or None
            The snake's points carried by optical flow (None: no flow; the
            model's motion is used in both directions).
        """
        if (pred_frames is None or prev_frames is None or snake.params.propagation != "model"
                or f in snake.user):
            return None
        prev = self.tracked[snake.name].get(f - self.direction)
        a = snake.anchors_at(f, later=self.direction < 0)
        if prev is None or a is None or len(a[0]) != len(prev):
            return None
        a0 = self.plane.world_to_pixels(self._anchor_world(*prev_frames, *a))
        a1 = self.plane.world_to_pixels(self._anchor_world(*pred_frames, *a))
        d_model = a1 - a0
        if flow_points is None:
            moved = prev + d_model
        else:
            normal = _polyline_normals(prev)
            tangent = np.stack([normal[:, 1], -normal[:, 0]], axis=1)
            d_flow = flow_points - prev
            moved = (prev + np.sum(d_flow * normal, axis=1, keepdims=True) * normal
                     + np.sum(d_model * tangent, axis=1, keepdims=True) * tangent)
        return np.clip(moved, 0.0, [self.plane.width, self.plane.height])

    def _anchor_world(self, wr, wp, segs, local):
        """World positions of anchors; world-segment anchors sit on the plate."""
        segs = np.asarray(segs, int)
        out = np.array(local, float)
        body = segs >= 0
        if np.any(body):
            out[body] = to_world(wr, wp, segs[body], out[body])
        out[~body, 2] = self.inputs.plate_depth
        return out

    def _reference(self, snake, f: int, prepared):
        """The snake's reference shape for frame ``f`` (latest reference frame <= f)."""
        from .contours import Reference

        rf = snake.reference_frame(f, later=self.direction < 0)
        cached = self.references.get(snake.name)
        if cached is not None and cached[0] == rf:
            return cached[1]
        pts = snake.user.get(rf)
        if pts is None:
            raise StageError(f"{snake.path}: reference frame {rf} has no user points")
        img = prepared if rf == f else _prepare_frame(self.shot, rf, self.inputs.prep)
        ref = Reference.from_points(np.asarray(pts, float), img, frame=rf)
        self.references[snake.name] = (rf, ref)
        return ref

    def _pins(self, f: int):
        """What the user keyed at ``f``: ``(segment indices, their key rotations, root
        translation key or None)``, or None when nothing is keyed there.

        A keyed pose holds at its key frame: the solve may move the other
        segments there, not these (paper 3.3: the user positions the model in
        key frames; the automatic repositioning is for the frames between).
        """
        inp = self.inputs
        idx = [i for i, (kt, _) in inp.rotation_keys.items() if np.any(np.asarray(kt) == f)]
        t_keyed = inp.translation_keys is not None and bool(
            np.any(np.asarray(inp.translation_keys[0]) == f))
        if not idx and not t_keyed:
            return None
        key_t, key_r = self._key_pose(f)
        idx = np.array(sorted(idx), dtype=int)
        return idx, key_r[idx], (key_t if t_keyed else None)

    def _solve(self, pose, anchors, points, vis, pins=None):
        """Solve the frame's pose from the anchored snakes (section 3.5).

        With ``TrackOptions.across_edges`` (default), a contour point pulls
        its anchor across the snake (along the snake's normal there) fully
        and along it only with ``tangent_weight``: a point that slid along a
        smooth edge says where the edge is, much less where along it the
        anchor sits (the aperture problem the paper's section 5 describes).
        The closed-form solve runs on targets ``A + d_n + w (d - d_n)`` with
        ``d = P - A`` and ``d_n`` its normal part, re-projected as the
        anchors move; the fixed point is a weighted point-to-line plus
        point-to-point fit, so a direction no edge constrains (a straight
        snake's own direction) is still held, weakly. World points pull fully.
        """
        from .solve import solve_frame

        inp = self.inputs
        if not anchors:
            return pose, {}, None
        h = inp.model.hierarchy
        names = list(anchors)
        segs = np.concatenate([anchors[n][0] for n in names])
        local = np.concatenate([anchors[n][1] for n in names])
        targets = np.concatenate([self.plane.pixels_to_world(points[n])[:, :2] for n in names])
        flags = {k: np.concatenate([np.full(len(anchors[n][0]), getattr(inp.snake(n), k))
                                    for n in names]) for k in ("translate", "in_plane", "out_of_plane")}
        weights = np.concatenate([vis[n] for n in names]).astype(float)
        body = segs >= 0
        across = self.options.across_edges and np.any(body)
        if across:
            normals = np.concatenate([_polyline_normals(points[n]) for n in names])
            normals[:, 1] *= -1.0  # image y down -> world Y up
        t, r = pose
        goal = targets
        for _ in range(self.options.across_iterations if across else 1):
            if across:
                wr, wp = forward_kinematics(h, r, t)
                a_xy = self._anchor_world(wr, wp, segs, local)[:, :2]
                goal = targets.copy()
                diff = targets - a_xy
                d_n = np.sum(diff * normals, axis=1, keepdims=True) * normals
                goal[body] = (a_xy + d_n + self.options.tangent_weight * (diff - d_n))[body]
            res = (self.options.solver or solve_frame)(
                h, r, t, segs, local, goal, translate=flags["translate"],
                in_plane=flags["in_plane"], out_of_plane=flags["out_of_plane"],
                weights=weights, options=self.solve_options)
            t, r = np.asarray(res.root_translation, float), np.asarray(res.rotations, float)
            if across:
                wr, wp = forward_kinematics(h, r, t)
                moved = np.max(np.abs(self._anchor_world(wr, wp, segs, local)[:, :2] - a_xy))
                if moved < self.options.across_tolerance * self.plane.units_per_pixel:
                    break
        if pins is not None:  # keyed segments keep their keys at their key frame
            idx, key_r, key_t = pins
            r = r.copy()
            r[idx] = np.where(np.sum(r[idx] * key_r, axis=1, keepdims=True) < 0, -key_r, key_r)
            if key_t is not None:
                t = np.asarray(key_t, float)
        upp = self.plane.units_per_pixel
        if across:
            wr, wp = forward_kinematics(h, r, t)
            a_xy = self._anchor_world(wr, wp, segs, local)[:, :2]
            dist = np.array(res.residuals, dtype=float)   # world points: seen moved by the world
            dist[body] = np.abs(np.sum((targets - a_xy) * normals, axis=1))[body]
        else:
            dist = np.array(res.residuals, dtype=float)
            if pins is not None and np.any(body):
                wr, wp = forward_kinematics(h, r, t)
                a_xy = self._anchor_world(wr, wp, segs, local)[:, :2]
                dist[body] = np.linalg.norm(targets - a_xy, axis=1)[body]
        residual_px, k = {}, 0
        for n in names:
            m = len(anchors[n][0])
            residual_px[n] = dist[k:k + m] / upp
            k += m
        world = None
        if np.any(~body) and res.world_translation is not None:
            world = (np.asarray(res.world_translation), float(res.world_rotation))
        return (t, r), residual_px, world


def _polyline_normals(points: np.ndarray) -> np.ndarray:
    """Unit normals ``(K, 2)`` of an open polyline at its points (pixels; central differences)."""
    tangent = np.gradient(np.asarray(points, float), axis=0)
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.where(norm > 1e-9, tangent / np.where(norm > 1e-9, norm, 1.0), 0.0)
    return np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)


def _prepare_frame(shot, frame: int, settings):
    from .prep import prepare

    return prepare(shot.read_frame(frame), settings)
