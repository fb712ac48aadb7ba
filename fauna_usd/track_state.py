"""One frame of a track, and what carries from one frame to the next.

:class:`TrackState` runs the steps of one frame in the paper's order (read the
plate, carry the snakes over, predict the pose, find hidden anchors, prepare
the plate, snap, solve, author a :class:`fauna_usd.results.FrameResult`; the
grey frames and the preparation only in windows around the snakes,
:mod:`fauna_usd.window`) and
keeps the last two frames of state; :func:`fauna_usd.track.track` runs it
frame after frame. Frames run forward (``direction=1``) or, in the backward
pass of a two-way track, backward (``direction=-1``).
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING

import numpy as np

from . import rotations as rot
from .contours.carry import anchor_world
from .errors import StageError
from .kinematics import forward_kinematics
from .prediction import TrackKeyPoses, predict_pose
from .results import FrameResult, SnakeResult, as_stored
from .solve import AcrossEdgeOptions, KeyPrior, solve_snakes
from .track_interval import IntervalMixin, make_interval
from .track_options import ROBUST_FLOOR_PX, TrackOptions, TrackSummary
from .track_points import PointsMixin

if TYPE_CHECKING:
    from .stage.shot import Shot
    from .stage.solve_io import SolveWriter
    from .stage.track_inputs import TrackInputs, TrackSnake

__all__ = ["Timer", "TrackState"]


class Timer:
    """``with timer("stage"):`` adds the block's wall time to ``table["stage"]``, seconds."""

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


class TrackState(PointsMixin, IntervalMixin):
    """What carries from one frame to the next (bounded: the last two frames), and one frame's steps."""

    def __init__(
        self,
        inputs: TrackInputs,
        shot: Shot,
        options: TrackOptions,
        writer,
        summary: TrackSummary,
        direction: int = 1,
    ):
        #: +1: frames in increasing order (the track); -1: the backward pass of
        #: ``TrackOptions.both_ways`` ("previous" is then the next frame).
        self.direction = int(direction)
        self.inputs = inputs
        self.shot = shot
        self.options = options
        self.writer = writer
        self.summary = summary
        self.timer = Timer(summary.timings)
        self.plane = shot.plane
        self.keys = (
            None
            if inputs.model is None
            else TrackKeyPoses(inputs.model.hierarchy, inputs.rotation_keys, inputs.translation_keys)
        )
        self.across = AcrossEdgeOptions(
            enabled=options.across_edges,
            iterations=options.across_iterations,
            tolerance=options.across_tolerance,
            tangent_weight=options.tangent_weight,
        )
        #: The solver's options with the tolerance and robust floor in world units.
        self.solve_options = inputs.solve_options
        if self.solve_options is not None and options.solve_tolerance is not None:
            upp = self.plane.units_per_pixel
            self.solve_options = dataclasses.replace(
                self.solve_options,
                tolerance=options.solve_tolerance * upp,
                robust_min_scale=ROBUST_FLOOR_PX * upp,
            )
        if self.solve_options is not None:
            self.solve_options = dataclasses.replace(
                self.solve_options, refine_iterations=options.solve_refine
            )
        self.tracked = {s.name: {} for s in inputs.snakes}
        self.prev_grey = None
        self.prev_frame = None
        self.prev_pose = None  # (root translation (3,), rotations (N, 4)) at prev_frame
        self.prev2_pose = None  # the same at prev_frame - 1
        self.references = {}
        from .contours.dense import FlowSettings

        #: Per snake, which points were lost at the previous frame.
        self.lost = {}
        #: Settings of the dense flow of "dense" snakes (documented defaults).
        self.flow_settings = FlowSettings()
        from .prefetch import Prefetch
        from .window import FrameWindow

        #: Where the plate is prepared and its flow frames made (:mod:`fauna_usd.window`).
        self.window = FrameWindow(
            (self.plane.height, self.plane.width),
            [s.params.propagation for s in inputs.snakes],
            self.flow_settings,
            enabled=options.window,
        )
        #: The plates, the next one decoded ahead (:meth:`plan` sets the order).
        self.reader = Prefetch(shot.frame_path, shot.read_plate, enabled=options.prefetch)
        self.visibility = None
        if not options.snakes_only and options.occlusion != "none" and inputs.anchored_any:
            from .occlusion import make_visibility

            self.visibility = make_visibility(
                inputs.model,
                self.plane,
                prefer=options.occlusion,
                adjacent_occlude=options.adjacent_occlusion,
            )
            summary.occlusion_method = self.visibility.method
        else:
            summary.occlusion_method = "none"
        #: The solve over each key interval (forward track with a model only), or None.
        self.interval = make_interval(inputs, options, self.plane, self.direction, self.keys)

    def plan(self, frames) -> None:
        """The frames :meth:`step` will be called with, in order (read ahead)."""
        self.reader.plan(frames)

    def close(self):
        self.reader.close()
        if self.visibility is not None:
            self.visibility.close()

    def _anchor_world(self, wr, wp, segs, local) -> np.ndarray:
        return anchor_world(wr, wp, segs, local, plate_depth=self.inputs.plate_depth)

    # -- resume ------------------------------------------------------------
    def restore(self, start: int) -> None:
        """Load the state a run would have had after frame ``start - 1``."""
        f = start - 1
        if f < self.shot.frames.start:
            return
        from .stage.track_inputs import read_solved_frame

        solved = read_solved_frame(self.shot, self.inputs, f)
        from .stage.solve_io import read_lost

        self.lost = read_lost(self.shot, [s.name for s in self.inputs.snakes], f)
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
            if self.interval is not None:  # the held end before the next interval
                self.interval.hold(f, self.keys.pose(f), solved.pose)
            self.prev2_pose = read_solved_frame(self.shot, self.inputs, f - 1).pose
        if got_any or solved.pose is not None:
            from .prep import prepare

            rgb = self.shot.read_frame(f)
            self.prev_grey = prepare(rgb, self.inputs.prep).grey_u8
            self.window.remember(rgb, self.prev_grey)
            self.prev_frame = f

    def restore_after(self, f: int, writer: SolveWriter, last: int) -> None:
        """Start the backward pass after frame ``f`` from the forward results written there
        (``last``: the last frame of the track; later frames are not this track's).

        Whatever an earlier part of the pass carried is dropped first, so the
        pass from ``f`` on is what a new backward pass started at ``f`` gives
        (a two-way track restarts its backward pass so at clean frames,
        :func:`fauna_usd.two_way.clean_split_frames`).
        """
        from .prep import prepare
        from .window import FrameWindow

        got = writer.read_frame(f)
        if got is None:
            return
        self.tracked = {s.name: {} for s in self.inputs.snakes}
        self.lost = {}
        self.prev_pose = self.prev2_pose = None
        self.window = FrameWindow(
            (self.plane.height, self.plane.width),
            [s.params.propagation for s in self.inputs.snakes],
            self.flow_settings,
            enabled=self.options.window,
        )
        h = self.inputs.model.hierarchy
        self.prev_pose = (got.root_translate - h.rest_offsets[0], got.rotations)
        keyed = self.keys.pins(f) is not None  # the forward pass wrote the keyed pose there
        wr, wp = forward_kinematics(h, self.prev_pose[1], self.prev_pose[0])
        for name, result in got.snakes.items():
            pts = result.points
            snake = self.inputs.snake(name)
            a = snake.anchors_at(f, later=True)
            if keyed and f not in snake.user and a is not None and len(a[0]) == len(pts):
                # A key frame the snake has no user points in: its points start where the
                # keyed pose puts its anchors (P = A, as in an anchor frame), not where the
                # forward pass's contour has drifted to by then.
                pts = np.clip(
                    self.plane.world_to_pixels(self._anchor_world(wr, wp, *a)),
                    0.0,
                    [self.plane.width, self.plane.height],
                )
            self.tracked[name][f] = pts
        nxt = writer.read_frame(f + 1) if f + 1 <= last else None
        self.prev2_pose = None if nxt is None else (nxt.root_translate - h.rest_offsets[0], nxt.rotations)
        rgb = self.shot.read_frame(f)
        self.prev_grey = prepare(rgb, self.inputs.prep).grey_u8
        self.window.remember(rgb, self.prev_grey)
        self.prev_frame = f

    # -- one frame -----------------------------------------------------------
    def step(self, f: int) -> None:
        from .contours import snap_frame
        from .contours.propagate import initial_points
        from .contours.snap import refine_across, side_weights

        inp = self.inputs
        tm = self.timer
        d = self.direction
        with tm("decode"):
            rgb = self.reader.read(f)
        with tm("prepare"):  # the grey frames of the carry, in the flow window
            grey, self.prev_grey = self.window.greys(rgb, inp.prep, self._window_points(f), self.prev_grey)
        pose = pred_frames = prev_frames = None
        if not self.options.snakes_only:
            pose = predict_pose(
                self.keys,
                f,
                self.prev_pose if self.prev_frame == f - d else None,
                self.prev2_pose,
                direction=d,
                velocity=self.options.velocity,
            )
            h = inp.model.hierarchy
            pred_frames = forward_kinematics(h, pose[1], pose[0])
            if self.prev_pose is not None and self.prev_frame == f - d:
                prev_frames = forward_kinematics(h, self.prev_pose[1], self.prev_pose[0])
        # Carry the snakes over.
        active, starts, sources = [], [], []
        with tm("propagate"):
            dense, flows = self._dense_flow(f, grey), {}
            for s in inp.snakes:
                if not s.enabled_at(f):
                    continue
                prev_ok = self.prev_frame == f - d
                carry = None if dense is None else (lambda p, n=s.name: flows.setdefault(n, dense.carry(p)))
                if d > 0:
                    pts, source = initial_points(
                        f,
                        s.params.propagation,
                        tracked=self.tracked[s.name],
                        user=s.user,
                        rigid=s.params.rigid,
                        prev_grey=self.prev_grey if prev_ok else None,
                        cur_grey=grey,
                        dense=carry,
                    )
                elif not any(u <= f for u in s.user):
                    continue  # the forward track has no points here either
                else:  # time mirrored: "earlier" frames are the later ones
                    pts, source = initial_points(
                        -f,
                        s.params.propagation,
                        tracked={-k: v for k, v in self.tracked[s.name].items()},
                        user={-k: v for k, v in s.user.items()},
                        rigid=s.params.rigid,
                        prev_grey=self.prev_grey if prev_ok else None,
                        cur_grey=grey,
                        dense=carry,
                    )
                if pts is None:
                    continue
                fc = flows.get(s.name) if source == "dense" else None
                carried = self._carry(
                    s,
                    f,
                    prev_frames,
                    pred_frames,
                    pts if source in ("flow", "dense") else None,
                    fc,
                    dense=dense if source == "dense" else None,
                )
                if carried is not None:
                    pts, source = carried, "model"
                elif source == "dense":  # no model: lost points follow the found ones
                    pts = self._follow_found(s, f, pts, fc)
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
                    vis[n] = vis_all[k : k + m]
                    k += m
            else:
                vis = {n: np.ones(len(anchors[n][0]), bool) for n in anchors}
        else:
            vis = {}
        matte = inp.matte(f)
        with tm("prepare"):  # the frame the snap reads, in the snap window around the carried points
            prepared = self.window.prepare(rgb, inp.prep, starts, [s.params for s in active], matte=matte)
        # Snap (user points are kept as placed).
        with tm("snap"):
            idx = [i for i, src in enumerate(sources) if src != "user"]
            if idx:
                refs = [self._reference(active[i], f, prepared) for i in idx]
                masks = [vis.get(active[i].name) for i in idx]
                snapped = snap_frame(
                    [starts[i] for i in idx], prepared, [active[i].params for i in idx], refs, masks
                )
                if self.options.subpixel:
                    prm = [active[i].params for i in idx]
                    side = (
                        (lambda pl, off: side_weights(pl, prepared, prm, refs, off))
                        if any(p.side > 0 for p in prm)
                        else None
                    )
                    snapped = refine_across(snapped, prepared.energy, masks, weights=side)
                for i, p in zip(idx, snapped):
                    starts[i] = p
            else:
                for s in active:
                    self._reference(s, f, prepared)
        points = {s.name: as_stored(p) for s, p in zip(active, starts)}
        confidence, lost = self._confidence(active, sources, points, flows, prepared)
        vis_seen = vis  # anchors seen; the solve also drops lost points (weight 0)
        vis = {n: v & ~lost[n] if n in lost and len(lost[n]) == len(v) else v for n, v in vis.items()}
        # Solve.
        residual_px = {}
        world = None
        mean_res = None
        if pose is not None:
            with tm("solve"):
                freedoms = {
                    n: (inp.snake(n).translate, inp.snake(n).in_plane, inp.snake(n).out_of_plane)
                    for n in anchors
                }
                solve_kw = dict(
                    hierarchy=inp.model.hierarchy,
                    anchors=anchors,
                    points=points,
                    visible=vis,
                    freedoms=freedoms,
                    plane=self.plane,
                    plate_depth=inp.plate_depth,
                    across=self.across,
                    solve_options=self.solve_options,
                    pins=self.keys.pins(f),
                    solver=self.options.solver,
                    start_from_prior=self.options.solve_from_keys,
                )
                sil = self._silhouette(matte)
                if sil is not None:
                    solve_kw["silhouette"] = sil
                fit = solve_snakes(
                    pose=pose,
                    prior=self._prior(f),
                    prior_turn=self.options.key_prior_turn,
                    misfit_floor=self.options.key_prior_floor,
                    prior_from_evidence=self.options.key_prior_evidence,
                    **solve_kw,
                )
                pose, residual_px, world = (fit.root_translation, fit.rotations), fit.residuals, fit.world
            if residual_px:
                allv = np.concatenate([residual_px[n][vis[n]] for n in residual_px])
                mean_res = float(allv.mean()) if len(allv) else float("nan")
                self.summary.mean_residual[f] = mean_res
        # Author.
        with tm("author"):
            result = FrameResult(
                snakes={
                    s.name: SnakeResult(
                        points[s.name],
                        vis_seen.get(s.name),
                        residual_px.get(s.name),
                        confidence[s.name],
                        lost[s.name],
                    )
                    for s in active
                }
            )
            if pose is not None:
                t, r = pose
                r = as_stored(rot.normalize(r))
                root_translate = t + inp.model.hierarchy.rest_offsets[0]
                result.rotations, result.root_translate = r, root_translate
                result.world, result.mean_residual = world, mean_res
                wr, wp = forward_kinematics(inp.model.hierarchy, r, t)
                for n, (segs, local) in anchors.items():
                    result.anchors_world[n] = self._anchor_world(wr, wp, segs, local)
                self.prev2_pose = self.prev_pose if self.prev_frame == f - d else None
                self.prev_pose = (np.asarray(root_translate, float) - inp.model.hierarchy.rest_offsets[0], r)
            if self.interval is not None and pose is not None:
                user = {s.name for s, src in zip(active, sources) if src == "user"}
                self._interval_add(f, result, solve_kw if anchors else None, fit if anchors else None, user)
            else:
                self.writer.write_frame(f, result)
        self.lost = lost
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

    def _window_points(self, f: int) -> list:
        """The points the carry into ``f`` starts from: each snake's previous
        (tracked or user) points and its user points at ``f``."""
        prev = f - self.direction
        out = []
        for s in self.inputs.snakes:
            out.append(self.tracked[s.name].get(prev, s.user.get(prev)))
            out.append(s.user.get(f))
        return [p for p in out if p is not None]

    def _silhouette(self, matte):
        """The solve's matte term of this frame (``TrackOptions.silhouette_weight``), or None:
        no matte, weight 0, or no refinement to carry it."""
        o = self.options
        if matte is None or not o.silhouette_weight or not o.solve_refine or self.solve_options is None:
            return None
        from .solve import Silhouette

        return Silhouette(matte, self.plane, self.inputs.model, weight=o.silhouette_weight)

    def _prior(self, f: int) -> KeyPrior | None:
        """The key prior of frame ``f``'s solve (``TrackOptions.key_prior``), or None."""
        o = self.options
        if o.key_prior <= 0:
            return None
        key_t, key_r = self.keys.pose(f)
        weight, translation_weight = o.key_prior, o.key_prior_translation
        if o.key_prior_beyond and o.key_prior_turn is not None:
            g, gt = self.keys.beyond_scales(f, self.inputs.fps)
            if np.any(g != 1.0):
                weight = weight / g
            translation_weight = translation_weight / gt
        return KeyPrior(key_r, key_t, weight=weight, translation_weight=translation_weight)

    def _reference(self, snake: TrackSnake, f: int, prepared):
        """The snake's reference shape for frame ``f`` (latest reference frame <= f)."""
        from .contours import Reference

        rf = snake.reference_frame(f, later=self.direction < 0)
        cached = self.references.get(snake.name)
        if cached is not None and cached[0] == rf:
            return cached[1]
        pts = snake.user.get(rf)
        if pts is None:
            raise StageError(f"{snake.path}: reference frame {rf} has no user points")
        img = prepared if rf == f else self.inputs.prepare(self.shot.read_frame(rf), rf)
        ref = Reference.from_points(
            np.asarray(pts, float), img, frame=rf, params=snake.params, inside=self._inside(snake, rf, pts)
        )
        self.references[snake.name] = (rf, ref)
        return ref

    def _inside(self, snake: TrackSnake, rf: int, pts):
        """Side of the snake toward its anchor segments' axes at the key pose of ``rf``
        (+1 / -1, :func:`fauna_usd.contours.params.inside_toward`), or None: side term
        off, ``fauna:insideSide`` set, or no anchors or model (the image decides)."""
        p = snake.params
        a = snake.anchors_at(rf)
        if p.side <= 0 or p.inside_side != "auto" or self.keys is None or a is None or len(a[0]) != len(pts):
            return None
        from .contours.params import inside_toward

        segs = np.asarray(a[0], int)
        if np.any(segs < 0):
            return None
        h = self.inputs.model.hierarchy
        wr, wp = forward_kinematics(h, *predict_pose(self.keys, rf)[::-1])
        tips = wp[segs] + np.einsum("kij,kj->ki", wr[segs], h.axes[segs] * h.lengths[segs, None])
        return inside_toward(pts, self.plane.world_to_pixels(wp[segs]), self.plane.world_to_pixels(tips))
