"""What the Dask workers run: one shot's steps, or one interval of a split shot, and the join.

Every task returns plain values (:class:`Prepared`, :class:`IntervalResult`,
:class:`~fauna_usd.batch.plan.ShotResult`) and never raises: an error is
caught in the task and travels as its one-line message, so an error that
does not pickle (pyrender's ``GLError``) never reaches Dask, and one broken
shot fails alone. The tracker makes its renderer inside
:func:`fauna_usd.track.track`, so each renderer belongs to the worker thread
that runs the task (an EGL context belongs to the thread that made it).
Progress goes to the client as Dask events (``Worker.log_event`` on
:attr:`BatchOptions.topic <fauna_usd.batch.plan.BatchOptions.topic>`).
"""

from __future__ import annotations

import contextlib
import importlib
import io
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from .plan import BatchOptions, ShotResult, choose_intervals, clean_split_frames, one_line, parse_filter
from .record import clear_record, inputs_digest, read_record, unchanged, write_record
from .timings import TaskTime, task_clock

__all__ = ["PROBE_SOURCE", "IntervalResult", "Prepared", "finish_shot", "prepare_shot", "track_interval"]

#: Source of the function each worker runs first (``Client.run``). It is sent by value
#: (defined outside any module), so it runs on a worker that cannot import fauna_usd and
#: says so.
PROBE_SOURCE = """
def probe(shots):
    import os, socket, sys
    out = {"host": socket.gethostname(), "pid": os.getpid(), "python": sys.executable}
    try:
        import fauna_usd
        import fauna_usd.batch.tasks
        out["version"] = fauna_usd.__version__
        out["package"] = os.path.dirname(os.path.abspath(fauna_usd.__file__))
    except Exception as exc:
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["missing"] = [s for s in shots if not os.path.isfile(os.path.join(s, "shot.usda"))]
    return out
"""


@dataclass
class Prepared:
    """A shot looked at before its steps run (:func:`prepare_shot`)."""

    shot: str
    status: str  # "run", "skip" or "failed"
    message: str = ""
    frames: int = 0  # frames of the shot (the progress bar's estimate)
    digest: str = ""  # inputs_digest when looked at
    #: ``(first, last, scratch folder)`` of each interval of a split track; empty: not split.
    intervals: list = field(default_factory=list)
    timing: TaskTime | None = None  # the prepare task on its worker


@dataclass
class IntervalResult:
    """One interval of a split shot tracked in its scratch copy (:func:`track_interval`)."""

    first: int
    last: int
    ok: bool
    message: str = ""
    frames: int = 0
    started: float = 0.0
    ended: float = 0.0
    timing: TaskTime | None = None  # the interval's task on its worker


def _reporter(topic: str, shot: str, part: str):
    """``progress(done, total, extra)`` that sends Dask events to the client (None off a worker)."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return None

    def report(done, total=None, extra=""):
        with contextlib.suppress(Exception):
            worker.log_event(
                topic,
                {
                    "shot": shot,
                    "part": part,
                    "done": int(done),
                    "total": None if total is None else int(total),
                },
            )

    return report


def track_options(options: BatchOptions, **kw):
    """The :class:`~fauna_usd.track.TrackOptions` of the batch's track step."""
    from ..track import TrackOptions

    return TrackOptions(
        occlusion=options.occlusion,
        checkpoint_every=options.checkpoint_every,
        both_ways=not options.one_way,
        **kw,
    )


# -- scratch copies of a split shot ------------------------------------------------------
def scratch_dir(shot_dir: Path, frames: range) -> Path:
    """Scratch copy of ``shot_dir`` for an interval: a hidden sibling, so paths relative to the
    shot that leave it (a model asset) resolve alike."""
    return shot_dir.parent / f".{shot_dir.name}.batch-{frames.start}-{frames.stop - 1}"


def remove_scratch(shot_dir: Path) -> None:
    for p in shot_dir.parent.glob(f".{shot_dir.name}.batch-*"):
        shutil.rmtree(p, ignore_errors=True)


def _make_scratch(shot_dir: Path, frames: range) -> Path:
    """Copy the shot's files (layers) and link its folders (plates) into a scratch folder."""
    dst = scratch_dir(shot_dir, frames)
    shutil.rmtree(dst, ignore_errors=True)
    dst.mkdir()
    for p in shot_dir.iterdir():
        if p.name.startswith("."):
            continue  # the lock, the batch record
        if p.is_dir():
            (dst / p.name).symlink_to(p.resolve(), target_is_directory=True)
        else:
            shutil.copy2(p, dst / p.name)
    return dst


def _split(shot, options: BatchOptions) -> list:
    """Intervals of a split track, their scratch copies made under the shot's lock; [] for one
    whole track (no clean split frame, or the last track leaves only a part to re-track)."""
    from ..incremental import input_record, plan
    from ..stage.lock import shot_lock
    from ..stage.solve_io import read_progress
    from ..stage.track_inputs import read_track_inputs
    from ..stage.validate import require_ready_for_track

    topts = track_options(options)
    with shot_lock(shot, "batch --split"):
        require_ready_for_track(shot.stage, str(shot.dir))
        inputs = read_track_inputs(shot)
        previous = read_progress(shot)
        if previous is not None:
            p = plan(
                previous,
                input_record(inputs, shot.frames, shot.plane),
                two_way=topts.both_ways,
                options_changed=dict(previous.get("options", {})) != topts.record(),
            )
            if not p.full:
                return []  # nothing, or only the end, to re-track: one incremental track
        cuts = clean_split_frames(inputs, shot.frames, velocity=topts.velocity, both_ways=topts.both_ways)
        intervals = choose_intervals(shot.frames, cuts, options.parts)
        if len(intervals) < 2:
            return []
        return [(iv.start, iv.stop - 1, str(_make_scratch(Path(shot.dir), iv))) for iv in intervals]


def prepare_shot(shot: str, options: BatchOptions) -> Prepared:
    """Open ``shot``, decide whether a rerun skips it, and plan a split track (timed:
    :attr:`Prepared.timing`)."""
    with task_clock("prepare", shot) as clock:
        out = _prepare(shot, options)
    out.timing = clock
    return out


def _prepare(shot: str, options: BatchOptions) -> Prepared:
    try:
        from ..stage.shot import Shot

        s = Shot.open(shot)
        record = options.record()
        digest = inputs_digest(s, record)
        remove_scratch(Path(s.dir))
        prev = read_record(s.dir)
        if unchanged(s.dir, prev, digest, record):
            when = time.strftime("%Y-%m-%d %H:%M", time.localtime(float(prev.get("finished", 0))))
            return Prepared(
                shot,
                "skip",
                f"skipped: unchanged since its last batch ({when})",
                frames=len(s.frames),
                digest=digest,
            )
        intervals = _split(s, options) if options.split and "track" in options.steps else []
        return Prepared(shot, "run", frames=len(s.frames), digest=digest, intervals=intervals)
    except Exception as exc:  # noqa: BLE001  (the shot fails alone, with its message)
        return Prepared(shot, "failed", one_line(exc))


def track_interval(shot: str, first: int, last: int, scratch: str, options: BatchOptions) -> IntervalResult:
    """Track frames ``first..last`` of a split shot in its scratch copy, starting afresh (timed:
    :attr:`IntervalResult.timing`)."""
    with task_clock("track", shot, f"{first}-{last}") as clock:
        out = _track_interval(shot, first, last, scratch, options)
    out.timing = clock
    return out


def _track_interval(shot: str, first: int, last: int, scratch: str, options: BatchOptions) -> IntervalResult:
    from ..stage.shot import Shot
    from ..stage.solve_join import start_empty
    from ..track import track

    t0 = time.time()
    try:
        s = Shot.open(scratch)
        start_empty(s)
        topts = track_options(options)
        # A two-way interval also tracks the next interval's first frame (a clean frame): its
        # backward pass starts there from the forward result, as a whole track's does.
        end = last + 1 if topts.both_ways and last + 1 < s.frames.stop else last
        track(
            s,
            track_options(options, frames=range(first, end + 1)),
            progress=_reporter(options.topic, shot, f"{first}-{last}"),
        )
        return IntervalResult(first, last, True, frames=last - first + 1, started=t0, ended=time.time())
    except Exception as exc:  # noqa: BLE001
        return IntervalResult(
            first, last, False, f"frames {first}..{last}: {one_line(exc)}", started=t0, ended=time.time()
        )


def _verb(name: str, argv: list) -> str:
    """Run ``fauna-usd NAME ARGV`` in this process; its last line of output, or raise.

    Its output is captured by redirecting the process's stdout and stderr for the
    call: with several threads a worker (``--nthreads`` above 1) other tasks' prints
    may land in it (nothing else is affected).
    """
    mod = importlib.import_module(f"fauna_usd.cli.{name.replace('-', '_')}")
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = int(mod.main([str(a) for a in argv]) or 0)
    except SystemExit as exc:  # argparse
        rc = exc.code if isinstance(exc.code, int) else 1
    lines = (out.getvalue() + err.getvalue()).strip().splitlines()
    if rc:
        raise RuntimeError(f"{name}: {lines[-1] if lines else f'exit {rc}'}")
    return out.getvalue().strip().splitlines()[-1] if out.getvalue().strip() else ""


def _resumable(shot, options: BatchOptions) -> bool:
    """Whether the last track of ``shot`` was stopped (Ctrl-C, a killed worker) and can be
    resumed: the whole shot, the same options, the same inputs (else it re-tracks)."""
    from ..incremental import input_record
    from ..stage.solve_io import read_progress
    from ..stage.track_inputs import read_track_inputs

    prog = read_progress(shot)
    if not prog or prog.get("complete", True) or not prog.get("inputs"):
        return False
    if (int(prog["first"]), int(prog["last"])) != (shot.frames.start, shot.frames.stop - 1):
        return False
    if dict(prog.get("options", {})) != track_options(options).record():
        return False
    current = input_record(read_track_inputs(shot), shot.frames, shot.plane)
    return dict(prog["inputs"]) == current


def finish_shot(
    shot: str, options: BatchOptions, prepared: Prepared, *intervals: IntervalResult
) -> ShotResult:
    """Run the steps of ``shot`` (joining its tracked intervals when split) and record them.

    :attr:`ShotResult.tasks <fauna_usd.batch.plan.ShotResult.tasks>` gets the times of the
    intervals' tasks, of the backward chunks its track gave to other workers (kind
    "backward") and of this one.
    """
    with task_clock("finish", shot) as clock:
        result = _finish(shot, options, prepared, *intervals)
    result.tasks = [r.timing for r in intervals if r.timing is not None] + list(result.tasks) + [clock]
    return result


def _finish(shot: str, options: BatchOptions, prepared: Prepared, *intervals: IntervalResult) -> ShotResult:
    from ..errors import StageError
    from ..incremental import input_record
    from ..stage.lock import shot_lock
    from ..stage.shot import Shot
    from ..stage.solve_join import join_solved
    from ..stage.track_inputs import read_track_inputs
    from ..stage.validate import require_ready_for_track
    from ..track import track

    result = ShotResult(shot, "ok", intervals=max(len(intervals), 1))
    shot_dir = Path(shot)
    try:
        clear_record(shot_dir)
        s = Shot.open(shot)
        record = options.record()
        done = []
        if "track" in options.steps and intervals:
            bad = [r for r in intervals if not r.ok]
            if bad:
                raise RuntimeError(bad[0].message)
            with shot_lock(s, "batch"):
                if inputs_digest(s, record) != prepared.digest:
                    raise StageError(
                        f"{shot}: the shot changed while its intervals were tracked; run the batch again"
                    )
                inputs = read_track_inputs(s)
                join_solved(
                    s,
                    [(r[2], range(r[0], r[1] + 1)) for r in prepared.intervals],
                    options=track_options(options).record(),
                    inputs=input_record(inputs, s.frames, s.plane),
                )
            remove_scratch(shot_dir)
            result.frames = sum(r.frames for r in intervals)
            result.seconds = max(r.ended for r in intervals) - min(r.started for r in intervals)
            done.append(f"track ({len(intervals)} intervals joined)")
        elif "track" in options.steps:
            with shot_lock(s, "batch"):
                require_ready_for_track(s.stage, shot)
                resume = _resumable(s, options)
                summary = track(
                    s,
                    track_options(options, incremental=not resume, resume=resume),
                    progress=_reporter(options.topic, shot, ""),
                )
            result.frames, result.seconds = len(summary.frames), summary.wall
            result.tasks = list(summary.tasks_elsewhere)  # its backward chunks on other workers
            plan = summary.plan
            done.append(
                "track (nothing to re-track)"
                if plan is not None and plan.start is None
                else f"track (resumed at frame {summary.resumed_from})"
                if resume
                else "track"
            )
            if summary.frames and summary.occlusion_method not in (options.occlusion, "none"):
                done[-1] += f" (occlusion {summary.occlusion_method}: no GL context on the worker)"
        outputs = []
        if "filter" in options.steps:
            _verb("filter", [shot, *parse_filter(options.filter)])
            done.append("filter")
        if "export" in options.steps:
            out = shot_dir / "export"
            out.mkdir(exist_ok=True)
            files = [out / f"{shot_dir.name}_skel.usda", out / f"{shot_dir.name}.bvh"]
            _verb(
                "export",
                [
                    shot,
                    "--skel",
                    files[0],
                    "--bvh",
                    files[1],
                    *(["--filtered"] if "filter" in options.steps else []),
                ],
            )
            outputs += [p.relative_to(shot_dir) for p in files]
            done.append("export")
        if "preview" in options.steps:
            _verb("preview", [shot, "--out", shot_dir / "preview"])
            outputs.append(Path("preview"))
            done.append("preview")
        s = Shot.open(shot)
        if inputs_digest(s, record) == prepared.digest:  # else: changed meanwhile, rerun next time
            write_record(
                shot_dir, inputs=prepared.digest, options=record, frames=result.frames, outputs=outputs
            )
        result.message = ", ".join(done)
    except Exception as exc:  # noqa: BLE001  (the shot fails alone, with its message)
        result.status, result.message = "failed", one_line(exc)
        if intervals:
            remove_scratch(shot_dir)
    return result
