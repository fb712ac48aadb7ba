"""The tracker: the steps of the paper's method in order, one time code after another.

Per frame (:class:`fauna_usd.track_state.TrackState`): read the plate (the
next one is read ahead on a thread, :mod:`fauna_usd.prefetch`), make its grey
frames and prepare it (:mod:`fauna_usd.prep`) in windows padded around the
snakes (:mod:`fauna_usd.window`), carry every snake over
(:func:`fauna_usd.contours.initial_points`, with the model:
:mod:`fauna_usd.contours.carry`), predict the pose (:mod:`fauna_usd.prediction`),
find which anchors the anatomy hides (:mod:`fauna_usd.occlusion`), snap the
contour points (:func:`fauna_usd.contours.snap_frame`), solve the pose
(:mod:`fauna_usd.solve.across_edges` on :mod:`fauna_usd.solve`), and author the
frame's :class:`fauna_usd.results.FrameResult` to solve.usda
(:mod:`fauna_usd.stage.solve_io`). Frames stream: only the last two frames of
state are kept. Progress is checkpointed every N frames with atomic saves, so
``--resume`` continues a killed run and ends with the same result as an
uninterrupted one. A checkpoint costs what it adds: after a run's first one,
the frames since the last go to a journal beside solve.usda, which is saved
whole again when the range is done (:mod:`fauna_usd.stage.solve_io`).

A two-way track (``TrackOptions.both_ways``) then runs the same steps with
the frame order reversed, from the last reset frame back to the first frame,
keeping its results in memory, and blends them into solve.usda frame by frame
(:mod:`fauna_usd.two_way`). A run killed during the backward pass resumes it
from the start of that pass.

With ``TrackOptions.contact_depth`` a last pass over the solved frames sets
the root's depth from the foot contacts (:mod:`fauna_usd.contact_depth`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING

import numpy as np

from .backward_pass import BackwardPool, Collector, backward_chunks, known_results, make_pool, run_chunk
from .errors import InputError, StageError
from .track_interval import interval_start
from .track_options import ROBUST_FLOOR_PX, TrackOptions, TrackSummary
from .track_state import Timer, TrackState
from .two_way import backward_restart_frames, blend_frame, clean_split_frames, forward_weights, reset_frames

if TYPE_CHECKING:
    from .stage.shot import Shot
    from .stage.solve_io import SolveWriter
    from .stage.track_inputs import TrackInputs

__all__ = ["ROBUST_FLOOR_PX", "TrackOptions", "TrackSummary", "forward_weights", "reset_frames", "track"]


def track(shot: Shot, options: TrackOptions | None = None, progress=None) -> TrackSummary:
    """Track ``shot`` and author the results to its solve.usda.

    Parameters
    ----------
    shot : fauna_usd.stage.shot.Shot
    options : TrackOptions, optional
    progress : callable, optional
        ``progress(done, total, extra)`` after each frame.

    Returns
    -------
    TrackSummary
    """
    from .incremental import input_record, plan
    from .stage.solve_io import SolveWriter, read_progress, recover_journal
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
    recover_journal(shot)  # an interrupted run's checkpoints, as if saved in solve.usda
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
        where = "the interrupted track's recorded solveTolerance" if options.resume else "--solve-tolerance"
        raise InputError(f"{where} must be a positive number of pixels, got {tol}")
    sw = options.silhouette_weight
    if not (math.isfinite(sw) and sw >= 0):
        raise InputError(f"--silhouette-weight must be a finite number >= 0, got {sw}")
    inputs = read_track_inputs(shot, model=not options.snakes_only)
    if not inputs.snakes:
        raise StageError(
            f"{shot.root_path}: the shot has no snakes to track (add one with fauna-usd snake add)"
        )
    writer = SolveWriter(shot, [s.name for s in inputs.snakes], snakes_only=options.snakes_only)
    if options.resume:
        writer.continue_journal()
    two_way = options.both_ways and not options.snakes_only
    # What this track reads, per frame; a resumed run keeps the record of the run it continues.
    record = prog.get("inputs") if options.resume else input_record(inputs, frames, shot.plane)
    previous = (
        read_progress(shot)
        if options.incremental and options.frames is None and not options.resume and options.solver is None
        else None
    )
    if previous is not None:
        summary.plan = plan(
            previous,
            record,
            two_way=two_way,
            options_changed=dict(previous.get("options", {})) != options.record(),
        )
        if summary.plan.start is None:
            return summary
        start = summary.plan.start
        if options.interval_sweeps > 0 and not summary.plan.full:
            # The interval solve reads every frame since the previous key: restart after it.
            start = interval_start(inputs, frames, start)
            if start != summary.plan.start:
                summary.plan = dataclasses.replace(
                    summary.plan,
                    start=start,
                    full=start == frames.start,
                    reason=f"{summary.plan.reason} at frame {summary.plan.start}; "
                    "the interval solve re-tracks from the previous key",
                )
    if options.resume:
        if start > frames.stop - 1 and (prog.get("complete", True) or not two_way):
            return summary
    elif options.frames is None and start == frames.start:
        writer.clear()
    else:
        writer.clear(range(start, frames.stop))
        if options.frames is None:  # an incremental track: leave what a full one leaves
            writer.drop_others()
    writer.make_specs()

    todo = range(start, frames.stop)
    # Resets of the whole shot weigh the passes (a sub-range's forward pass carries on from
    # the solve before it); the backward pass starts at the last reset inside the range.
    resets = reset_frames(inputs, shot.frames) if two_way else np.zeros(0, int)
    inside = resets[(resets >= frames.start) & (resets < frames.stop)]
    back = range(int(inside[-1]) - 1, frames.start - 1, -1) if len(inside) else range(0)
    if summary.plan is not None and not summary.plan.full:
        back = range(0)  # the change comes after the backward pass's frames (plan())
    # With no key-pose or user-point frame after the range's first, there is nothing to track
    # backward from: the two-way track (the default) is the forward pass alone, said by no warning.
    total = len(todo) + len(back)
    t_wall = time.perf_counter()
    chunks, sent = _backward_plan(shot, inputs, options, frames, back), set()
    pool = make_pool(shot.dir, inputs, options, chunks)  # starts while the forward pass runs
    state = TrackState(inputs, shot, options, writer, summary)
    try:
        state.restore(start)
        state.plan(todo)
        due = False
        for k, f in enumerate(todo):
            state.step(f)
            done_all = f == frames.stop - 1
            if done_all:
                state.flush()  # the last interval, held at one end only
            # Frames waiting for their interval's key frame are not written yet: a
            # checkpoint waits for them (a resume then starts after a key frame).
            due = due or (k + 1) % options.checkpoint_every == 0
            if (due and not state.pending) or done_all:
                due = False
                with state.timer("author"):
                    writer.checkpoint(
                        first=frames.start,
                        last=frames.stop - 1,
                        done=f,
                        options=options.record(),
                        inputs=record,
                        complete=False if two_way else None,
                    )
            if pool is not None and not state.pending:
                _feed(pool, chunks, sent, writer, upto=f)
            if progress:
                r = summary.mean_residual.get(f)
                progress(k + 1, total, "" if r is None else f"residual {r:5.2f}px")
    except BaseException:
        if pool is not None:
            pool.close()
        raise
    finally:
        state.close()
    if two_way:
        try:
            _track_backward(
                shot,
                inputs,
                options,
                writer,
                summary,
                frames,
                resets,
                back,
                chunks=chunks,
                pool=pool,
                sent=sent,
                progress=None if progress is None else (lambda k: progress(len(todo) + k, total, "backward")),
            )
        finally:
            if pool is not None:
                pool.close()
    # The whole range is done: one last save when the backward pass blended frames in or the
    # contact pass rewrote root depths since the forward pass's own last checkpoint.
    resave = two_way
    if options.contact_depth and not options.snakes_only:
        with Timer(summary.timings)("author"):
            resave = _contact_depth_pass(shot, inputs, writer, frames) or resave
    if resave:
        with Timer(summary.timings)("author"):
            writer.checkpoint(
                first=frames.start,
                last=frames.stop - 1,
                done=frames.stop - 1,
                options=options.record(),
                inputs=record,
                complete=True,
            )
    summary.wall = time.perf_counter() - t_wall
    return summary


def _contact_depth_pass(shot: Shot, inputs: TrackInputs, writer: SolveWriter, frames: range) -> bool:
    """The root depth from foot contacts over the solved frames (:mod:`fauna_usd.contact_depth`).

    The keys' interpolated root depth is the base (what the track keeps), so
    running it again gives the same depths. Nothing without root translation
    keys. Returns whether anything was written.
    """
    from .contact_depth import contact_depth
    from .kinematics import interpolate_translation

    if inputs.translation_keys is None or inputs.model is None:
        return False
    got, rots, roots = writer.read_root_depths(frames)
    if len(got) < 2:
        return False
    kt, kv = inputs.translation_keys
    kt = np.asarray(kt, float).reshape(-1)
    key_z = interpolate_translation(kt, np.asarray(kv, float).reshape(len(kt), 3), got)[:, 2]
    new, _ = contact_depth(
        inputs.model.hierarchy,
        rots,
        roots,
        key_z,
        np.isin(got, kt),
        shot.plane.units_per_pixel,
        shot.fps,
    )
    for f, v in zip(got.tolist(), new):
        writer.write_root_translate(f, v)
    return True


def _backward_plan(
    shot: Shot, inputs: TrackInputs, options: TrackOptions, frames: range, back: range
) -> list:
    """The backward pass's chunks (:func:`fauna_usd.backward_pass.backward_chunks`), topmost first,
    when it restarts at user-point frames (``TrackOptions.backward_restarts == "user"``); else []."""
    if not len(back) or options.backward_restarts != "user":
        return []
    restarts = set(
        backward_restart_frames(inputs, shot.frames, velocity=options.velocity, at_user_points=True).tolist()
    )
    clean = set(clean_split_frames(inputs, shot.frames, velocity=options.velocity, both_ways=True).tolist())
    full = set(reset_frames(inputs, shot.frames).tolist())  # forward weight 1 in the blend
    return backward_chunks(back, restarts, clean, frames.stop - 1, full=full)


def _feed(pool: BackwardPool, chunks: list, sent: set, writer, *, upto: int | None = None) -> None:
    """Give the pool every chunk below the topmost whose forward start is written (``upto``: the
    forward pass's last frame so far; None: it ended)."""
    for c in chunks[1:]:
        if c in sent or (upto is not None and max(c.needs) > upto):
            continue
        known = known_results(writer, c, final=upto is None)
        if known is not None:
            pool.submit(c, known)
            sent.add(c)


def _track_backward(
    shot: Shot,
    inputs: TrackInputs,
    options: TrackOptions,
    writer: SolveWriter,
    summary: TrackSummary,
    frames: range,
    resets: np.ndarray,
    back: range,
    progress,
    chunks: list = (),
    pool: BackwardPool | None = None,
    sent: set = frozenset(),
) -> None:
    """The backward pass of a two-way track, blended into solve.usda (``TrackOptions.both_ways``).

    The pass starts from the forward result at the last reset frame and runs
    to the first frame with the frame order reversed (``TrackState`` with
    ``direction=-1``), starting afresh from the forward result at every
    restart frame on its way (:func:`fauna_usd.two_way.backward_restart_frames`):
    the clean frames (nothing the pass carried is read there, so only rounding
    changes, and each interval between clean frames is what a split track of
    it gives) and, with ``backward_restarts == "user"``, every frame where
    each snake has user points. In that case the pass runs as ``chunks``
    (:mod:`fauna_usd.backward_pass`), those behind the topmost on ``pool``'s
    process when there is one (``sent``: those already given to it). Each
    frame the forward pass did not fully weigh is then
    :func:`fauna_usd.two_way.blend_frame` of both passes.
    """
    if not len(back):
        return
    if chunks:
        results = _backward_chunks(shot, inputs, options, writer, summary, chunks, pool, sent, progress)
    else:
        results = _backward_in_one(shot, inputs, options, writer, summary, frames, back, progress)
    _blend_backward(shot, inputs, options, writer, summary, resets, results)


def _add_timings(summary: TrackSummary, timings: dict) -> None:
    """Add a chunk's seconds per stage to the track's."""
    for k, v in timings.items():
        summary.timings[k] = summary.timings.get(k, 0.0) + v


def _backward_chunks(shot, inputs, options, writer, summary, chunks, pool, sent, progress) -> dict:
    """The backward pass as independent chunks; ``{frame: FrameResult}``."""
    done = 0
    results = {}

    def local(c):
        nonlocal done
        got, timings = run_chunk(inputs, shot, options, c, writer)
        results.update(got)
        _add_timings(summary, timings)
        done += len(c.frames)
        if progress:
            progress(done)

    if pool is not None:
        _feed(pool, chunks, sent, writer)
    local(chunks[0])  # the topmost, ready only now: here, while the pool tracks the rest
    for c in sorted((c for c in chunks[1:] if c not in sent), key=lambda c: -c.hi):
        local(c)  # not given to the pool (none, or it never got their start)
    while pool is not None:
        c = pool.take_back()  # the latest not started there yet, while it goes on with the earliest
        if c is None:
            break
        local(c)
    if pool is not None:
        for c, got in pool.results().items():
            if got is None:  # its process died: here instead
                local(c)
                continue
            got, timings = got
            results.update(got)
            summary.backward_frames_elsewhere += len(c.frames)
            _add_timings(summary, timings)
            done += len(c.frames)
            if progress:
                progress(done)
    summary.backward_frames += sum(len(c.frames) for c in chunks)
    summary.tasks_elsewhere.extend(getattr(pool, "task_times", ()))
    return results


def _backward_in_one(shot, inputs, options, writer, summary, frames, back, progress) -> dict:
    """The backward pass in one state, restarted at clean frames; ``{frame: FrameResult}``."""
    part = TrackSummary(timings=summary.timings)
    collector = Collector()
    state = TrackState(inputs, shot, options, collector, part, direction=-1)
    # At a clean frame the pass starts afresh from the forward result there, as the pass of
    # an interval of a split track ending at that frame does (batch --split).
    clean = set(clean_split_frames(inputs, shot.frames, velocity=options.velocity, both_ways=True).tolist())
    try:
        state.restore_after(int(back.start) + 1, writer, frames.stop - 1)
        state.plan(back)
        for k, f in enumerate(back):
            if f + 1 in clean and f + 1 != back.start + 1:
                state.restore_after(f + 1, writer, f + 1)
            state.step(f)
            summary.backward_frames += 1
            if progress:
                progress(k + 1)
    finally:
        state.close()
    return collector.frames


def _blend_backward(shot, inputs, options, writer, summary, resets, results: dict) -> None:
    """Blend the backward results into solve.usda (:func:`fauna_usd.two_way.blend_frame`)."""
    fr = np.array(sorted(results), dtype=int)
    weights = dict(zip(fr.tolist(), forward_weights(fr, resets)))
    with Timer(summary.timings)("author"):
        for f in fr:
            w = float(weights[int(f)])
            fwd, bwd = writer.read_frame(int(f)), results[int(f)]
            if fwd is None or w >= 1.0 or bwd.rotations is None:
                continue
            anchors = {name: inputs.snake(name).anchors_at(int(f)) for name in fwd.snakes}
            blended = blend_frame(
                fwd,
                bwd,
                w,
                inputs.model.hierarchy,
                anchors,
                shot.plane,
                plate_depth=inputs.plate_depth,
                across_edges=options.across_edges,
            )
            writer.write_frame(int(f), blended)
            if blended.mean_residual is not None:
                summary.mean_residual[int(f)] = blended.mean_residual
