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

This is the only module that sequences the rooms; it holds no algorithm.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import rotations as rot
from .errors import InputError, StageError
from .kinematics import forward_kinematics, interpolate_pose, to_world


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
    """

    frames: range | None = None
    snakes_only: bool = False
    resume: bool = False
    checkpoint_every: int = 10
    occlusion: str = "egl"

    def record(self) -> dict:
        """The options that must match between a run and its resume."""
        return {"snakesOnly": self.snakes_only, "occlusion": self.occlusion}


@dataclass
class TrackSummary:
    """What a track did: frames, residuals per frame (px), time per stage (s)."""

    frames: list = field(default_factory=list)
    mean_residual: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    wall: float = 0.0
    occlusion_method: str = ""
    resumed_from: int | None = None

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
    all_frames = shot.frames
    frames = options.frames or all_frames
    for f in (frames.start, frames.stop - 1):
        shot.check_frame(f)
    inputs = read_track_inputs(shot, model=not options.snakes_only)
    if not inputs.snakes:
        raise StageError(f"{shot.root_path}: the shot has no snakes to track "
                         "(add one with fauna-usd snake add)")
    writer = SolveWriter(shot, [s.name for s in inputs.snakes], snakes_only=options.snakes_only)
    summary = TrackSummary()
    start = frames.start
    if options.resume:
        prog = read_progress(shot)
        if prog is None:
            raise StageError(f"{shot.layer('solve').realPath}: no interrupted track to resume")
        if dict(prog.get("options", {})) != options.record():
            raise InputError(f"--resume: the interrupted track ran with {dict(prog['options'])}, "
                             f"not {options.record()}")
        frames = range(int(prog["first"]), int(prog["last"]) + 1)
        start = int(prog["lastFrame"]) + 1
        summary.resumed_from = start
        if start > frames.stop - 1:
            return summary
    elif options.frames is None:
        writer.clear()
    else:
        writer.clear(frames)
    writer.make_specs()

    state = _State(inputs, shot, options, writer, summary)
    state.restore(start)
    todo = range(start, frames.stop)
    t_wall = time.perf_counter()
    try:
        for k, f in enumerate(todo):
            state.step(f)
            done_all = f == frames.stop - 1
            if (k + 1) % options.checkpoint_every == 0 or done_all:
                with state.timer("author"):
                    writer.checkpoint(first=frames.start, last=frames.stop - 1, done=f,
                                      options=options.record())
            if progress:
                r = summary.mean_residual.get(f)
                progress(k + 1, len(todo), "" if r is None else f"residual {r:5.2f}px")
    finally:
        state.close()
        summary.wall = time.perf_counter() - t_wall
    return summary


class _State:
    """What carries from one frame to the next (bounded: the last two frames)."""

    def __init__(self, inputs, shot, options, writer, summary):
        self.inputs = inputs
        self.shot = shot
        self.options = options
        self.writer = writer
        self.summary = summary
        self.timer = _Timer(summary.timings)
        self.plane = shot.plane
        self.tracked = {s.name: {} for s in inputs.snakes}
        self.prev_grey = None
        self.prev_frame = None
        self.prev_pose = None  # (root translation (3,), rotations (N, 4)) relative to rest
        self.references = {}
        self.visibility = None
        if not options.snakes_only and options.occlusion != "none" and inputs.anchored_any:
            from .occlusion import make_visibility

            self.visibility = make_visibility(inputs.model, self.plane, prefer=options.occlusion)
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
        if got_any or solved.pose is not None:
            from .prep import prepare

            self.prev_grey = prepare(self.shot.read_frame(f), self.inputs.prep).grey_u8
            self.prev_frame = f

    # -- one frame -----------------------------------------------------------
    def predict(self, f: int):
        """Predicted pose at ``f``: the previous solve moved by the keys' change."""
        inp = self.inputs
        h = inp.model.hierarchy
        key_t, key_r = interpolate_pose(h, inp.rotation_keys, inp.translation_keys, [f])
        key_t, key_r = key_t[0] - h.rest_offsets[0], key_r[0]
        if self.prev_pose is None or self.prev_frame != f - 1:
            return key_t, key_r
        pk_t, pk_r = interpolate_pose(h, inp.rotation_keys, inp.translation_keys, [f - 1])
        pk_t, pk_r = pk_t[0] - h.rest_offsets[0], pk_r[0]
        prev_t, prev_r = self.prev_pose
        delta = rot.multiply(rot.conjugate(pk_r), key_r)
        pred_r = rot.normalize(rot.multiply(prev_r, delta))
        pred_t = prev_t + (key_t - pk_t)
        # Segments keyed exactly at f take their key: the user said so.
        for i, (kt, kq) in inp.rotation_keys.items():
            if np.any(np.asarray(kt) == f):
                pred_r[i] = key_r[i]
        if inp.translation_keys is not None and np.any(np.asarray(inp.translation_keys[0]) == f):
            pred_t = key_t
        return pred_t, pred_r

    def step(self, f: int) -> None:
        from .contours import snap_frame
        from .contours.propagate import initial_points
        from .prep import prepare

        inp = self.inputs
        tm = self.timer
        with tm("decode"):
            rgb = self.shot.read_frame(f)
        with tm("prepare"):
            prepared = prepare(rgb, inp.prep)
            grey = prepared.grey_u8
        # Carry the snakes over.
        active, starts, sources = [], [], []
        with tm("propagate"):
            for s in inp.snakes:
                if not s.enabled_at(f):
                    continue
                prev_ok = self.prev_frame == f - 1
                pts, source = initial_points(
                    f, s.params.propagation, tracked=self.tracked[s.name], user=s.user,
                    rigid=s.params.rigid, prev_grey=self.prev_grey if prev_ok else None,
                    cur_grey=grey)
                if pts is None:
                    continue
                active.append(s)
                # Propagation (flow) may carry points off the plate: keep them on it.
                starts.append(np.clip(np.asarray(pts, float), 0.0, [self.plane.width, self.plane.height]))
                sources.append(source)
        # Pose prediction and occlusion.
        pose = None
        anchors = {}
        if not self.options.snakes_only:
            pred_t, pred_r = self.predict(f)
            pose = (pred_t, pred_r)
            wr, wp = forward_kinematics(inp.model.hierarchy, pred_r, pred_t)
            for s, pts in zip(active, starts):
                a = s.anchors_at(f)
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
                snapped = snap_frame([starts[i] for i in idx], prepared,
                                     [active[i].params for i in idx], refs,
                                     [vis.get(active[i].name) for i in idx])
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
                pose, residual_px, world = self._solve(pose, anchors, points, vis)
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
                self.prev_pose = (np.asarray(root_translate, float) - inp.model.hierarchy.rest_offsets[0], r)
            self.writer.write_frame(f, snakes=out, anchors_world=anchors_world, **kwargs)
        # Keep the last two frames only.
        for s in inp.snakes:
            tr = self.tracked[s.name]
            if s.name in points:
                tr[f] = points[s.name]
            for old in [k for k in tr if k < f - 1]:
                del tr[old]
        self.prev_grey = grey
        self.prev_frame = f
        self.summary.frames.append(f)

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

        rf = snake.reference_frame(f)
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

    def _solve(self, pose, anchors, points, vis):
        from .solve import solve_frame

        inp = self.inputs
        if not anchors:
            return pose, {}, None
        names = list(anchors)
        segs = np.concatenate([anchors[n][0] for n in names])
        local = np.concatenate([anchors[n][1] for n in names])
        targets = np.concatenate([self.plane.pixels_to_world(points[n])[:, :2] for n in names])
        flags = {k: np.concatenate([np.full(len(anchors[n][0]), getattr(inp.snake(n), k))
                                    for n in names]) for k in ("translate", "in_plane", "out_of_plane")}
        weights = np.concatenate([vis[n] for n in names]).astype(float)
        res = solve_frame(inp.model.hierarchy, pose[1], pose[0], segs, local, targets,
                          translate=flags["translate"], in_plane=flags["in_plane"],
                          out_of_plane=flags["out_of_plane"], weights=weights,
                          options=inp.solve_options)
        upp = self.plane.units_per_pixel
        residual_px, k = {}, 0
        for n in names:
            m = len(anchors[n][0])
            residual_px[n] = np.asarray(res.residuals[k:k + m]) / upp
            k += m
        world = None
        if np.any(segs < 0) and res.world_translation is not None:
            world = (np.asarray(res.world_translation), float(res.world_rotation))
        return (np.asarray(res.root_translation, float), np.asarray(res.rotations, float)), residual_px, world


def _prepare_frame(shot, frame: int, settings):
    from .prep import prepare

    return prepare(shot.read_frame(frame), settings)
