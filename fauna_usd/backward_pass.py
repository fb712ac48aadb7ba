"""The backward pass of a two-way track as independent chunks, on a second process when it pays.

With ``TrackOptions.backward_restarts == "user"`` the backward pass of a
two-way track starts afresh from the forward result at every frame where each
snake has user points (:func:`fauna_usd.two_way.backward_restart_frames`).
It then falls into *chunks*: each starts from the forward result at its
restart frame and steps down to the next restart frame below it, reading
nothing from another chunk. A chunk can run as soon as the forward pass has
written its start, so while the forward pass goes on in this process a second
one (spawned, with its own GL context) tracks the chunks behind it
(:class:`BackwardPool`); inside a Dask worker, which may not start a
process, the cluster's other workers do (:class:`DaskChunks`). The topmost
chunk, ready only when the forward pass ends, runs here, and so does every
chunk nobody has started by then, taken back one at a time. Each chunk runs in a fresh :class:`fauna_usd.track_state.TrackState`
wherever it runs, so the result does not depend on where or in which order.

Frames are the shot's frame numbers; the results are
:class:`fauna_usd.results.FrameResult` as the forward pass writes them.
"""

from __future__ import annotations

import multiprocessing
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .track_options import TrackSummary

if TYPE_CHECKING:
    from .results import FrameResult
    from .stage.shot import Shot
    from .stage.track_inputs import TrackInputs
    from .track_options import TrackOptions

__all__ = [
    "BackwardPool",
    "Chunk",
    "Collector",
    "DaskChunks",
    "backward_chunks",
    "make_pool",
    "pool_wanted",
    "run_chunk",
]

#: Environment variable with the default of ``TrackOptions.jobs`` when it is 0 (auto).
JOBS_ENV = "FAUNA_USD_TRACK_JOBS"
#: Fewest backward frames outside the topmost chunk for which a second process pays for its
#: start (spawning it and importing the tracker and pyrender there: about 2 s of CPU here).
MIN_POOL_FRAMES = 20


@dataclass(frozen=True)
class Chunk:
    """Frames ``hi`` down to ``lo`` of the backward pass, started from the forward result at ``start``.

    ``last`` is :meth:`fauna_usd.track_state.TrackState.restore_after`'s
    ``last``: the forward result at ``start + 1`` is read too when
    ``start < last``.
    """

    hi: int
    lo: int
    start: int
    last: int

    @property
    def frames(self) -> range:
        """The frames stepped, in order (descending)."""
        return range(self.hi, self.lo - 1, -1)

    @property
    def needs(self) -> tuple:
        """The forward frames the chunk starts from."""
        return (self.start, self.start + 1) if self.start < self.last else (self.start,)


def backward_chunks(back: range, restarts, keyed_clean, last: int, full=frozenset()) -> list:
    """The chunks of a backward pass over ``back`` (descending frames), topmost first.

    A chunk's lowest frames where the forward pass has the whole weight (``full``: the
    reset frames, :func:`fauna_usd.two_way.forward_weights` 1) are not stepped: nothing
    of the backward pass is kept there and nothing after them reads them (a chunk's
    lowest frame is a restart frame, where the next chunk starts afresh from the
    forward result).

    Parameters
    ----------
    back : range
        The backward pass's frames, descending (its first is the frame below
        the last reset).
    restarts : set of int
        Frames where the pass starts afresh from the forward result
        (:func:`fauna_usd.two_way.backward_restart_frames`).
    keyed_clean : set of int
        Those that are clean frames (:func:`fauna_usd.two_way.clean_split_frames`):
        restored as a split interval's end (nothing after them is read).
    last : int
        The track's last frame.
    full : set of int, optional
        Frames the blend takes from the forward pass alone (the reset frames).

    Returns
    -------
    list of Chunk
        Chunks with no frame left to step are left out.
    """
    out, hi, start, lim, prev = [], None, None, last, None
    for f in back:
        if hi is None:
            hi, start, lim = f, f + 1, last
        elif f + 1 in restarts:
            out.append(Chunk(hi, prev, start, lim))
            hi, start = f, f + 1
            lim = start if start in keyed_clean else last
        prev = f
    if hi is not None:
        out.append(Chunk(hi, prev, start, lim))
    trimmed = []
    for c in out:
        lo = c.lo
        while lo <= c.hi and lo in full:
            lo += 1
        if lo <= c.hi:
            trimmed.append(Chunk(c.hi, lo, c.start, c.last))
    return trimmed


class _Known:
    """The forward results a chunk starts from, as ``SolveWriter.read_frame`` gives them."""

    def __init__(self, frames: dict):
        self.frames = frames

    def read_frame(self, frame: int):
        return self.frames.get(int(frame))


class Collector:
    """Stands in for the :class:`fauna_usd.stage.solve_io.SolveWriter` in the backward pass:
    keeps each frame's results in memory."""

    def __init__(self):
        self.frames: dict = {}

    def write_frame(self, frame: int, result) -> None:
        self.frames[int(frame)] = result


def run_chunk(inputs: TrackInputs, shot: Shot, options: TrackOptions, chunk: Chunk, source) -> tuple:
    """Track one chunk in a fresh state; ``({frame: FrameResult}, {stage: seconds})``.

    ``source`` has ``read_frame(frame)`` with the forward results of
    ``chunk.needs`` (the :class:`fauna_usd.stage.solve_io.SolveWriter`, or
    what a pool process was sent).
    """
    from .track_state import TrackState

    part = TrackSummary()
    collector = Collector()
    state = TrackState(inputs, shot, options, collector, part, direction=-1)
    try:
        state.restore_after(chunk.start, source, chunk.last)
        state.plan(chunk.frames)
        for f in chunk.frames:
            state.step(f)
    finally:
        state.close()
    return collector.frames, part.timings


def pool_wanted(options: TrackOptions, chunks: list) -> bool:
    """Whether a second process should track ``chunks[1:]`` (``TrackOptions.jobs``)."""
    jobs = int(options.jobs)
    if jobs == 0:
        env = os.environ.get(JOBS_ENV, "").strip()
        jobs = int(env) if env.isdigit() else min(2, len(os.sched_getaffinity(0)))
    if jobs < 2 or options.solver is not None or len(chunks) < 2:
        return False
    if multiprocessing.current_process().daemon:
        return False  # a Dask worker or another pool's process: it may not start children
    return sum(len(c.frames) for c in chunks[1:]) >= MIN_POOL_FRAMES


# -- the second process --------------------------------------------------------
_WORKER: dict = {}


def _init(shot_dir: str, inputs, options) -> None:
    from .stage.shot import Shot

    _WORKER.update(shot=Shot.open(shot_dir), inputs=inputs, options=options)


def _warm() -> None:
    """Import what a chunk needs while the forward pass runs."""
    from . import track_state  # noqa: F401
    from .occlusion import make_visibility  # noqa: F401


def _run(chunk: Chunk, known: dict) -> tuple:
    try:
        return run_chunk(_WORKER["inputs"], _WORKER["shot"], _WORKER["options"], chunk, _Known(known))
    except Exception as exc:  # noqa: BLE001 - GL errors do not pickle: re-raised as plain errors
        from .cli import describe

        raise RuntimeError(f"backward pass, frames {chunk.hi}..{chunk.lo}: {describe(exc)}") from None


class BackwardPool:
    """A spawned process that tracks the chunks of a backward pass given to it.

    Parameters
    ----------
    shot_dir : str
        The shot folder (the process opens it to read plates).
    inputs : fauna_usd.stage.track_inputs.TrackInputs
        This track's inputs (sent, not read again: they are what this track read).
    options : fauna_usd.track_options.TrackOptions
    """

    def __init__(self, shot_dir: str, inputs: TrackInputs, options: TrackOptions):
        from concurrent.futures import ProcessPoolExecutor

        self.executor = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init,
            initargs=(str(shot_dir), inputs, options),
        )
        self.futures: dict = {}  # Chunk -> Future
        self.executor.submit(_warm)

    def submit(self, chunk: Chunk, known: dict) -> None:
        """Track ``chunk`` there, from the forward results ``known`` (``{frame: FrameResult}``)."""
        self.futures[chunk] = self.executor.submit(_run, chunk, known)

    def take_back(self):
        """The latest chunk not started there yet, taken back to run here; None: none left.

        One at a time: while this process tracks it, the other goes on with
        the earliest ones."""
        for c in reversed(list(self.futures)):
            if self.futures[c].cancel():
                del self.futures[c]
                return c
        return None

    def results(self) -> dict:
        """``{Chunk: ({frame: FrameResult}, timings) or None}`` of every chunk it tracks (waits);
        None where its process ended before the chunk did (killed, out of memory): the
        caller tracks that one itself. An error of the chunk's own is raised."""
        from concurrent.futures.process import BrokenProcessPool

        out = {}
        for c, fut in self.futures.items():
            try:
                out[c] = fut.result()
            except BrokenProcessPool:
                out[c] = None
        return out

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)


def _claim(folder: str, chunk: Chunk) -> bool:
    """Claim ``chunk`` for this process (atomic create of a file in ``folder``); whether it got it."""
    try:
        os.close(os.open(os.path.join(folder, f"{chunk.hi}"), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    except FileNotFoundError:
        return False  # the track is over and its claims removed
    return True


def _dask_run(claims: str, shot_dir: str, inputs, options, chunk: Chunk, known: dict):
    """A chunk as a Dask task (:class:`DaskChunks`), if the track did not take it back first;
    its renderer is made in the task's thread. None: taken back."""
    from .batch.timings import task_clock
    from .stage.shot import Shot

    if not _claim(claims, chunk):
        return None
    try:
        with task_clock("backward", shot_dir, f"{chunk.hi}-{chunk.lo}") as clock:
            got, timings = run_chunk(inputs, Shot.open(shot_dir), options, chunk, _Known(known))
        return got, timings, clock
    except Exception as exc:  # noqa: BLE001 - GL errors do not pickle: re-raised as plain errors
        from .cli import describe

        raise RuntimeError(f"backward pass, frames {chunk.hi}..{chunk.lo}: {describe(exc)}") from None


class DaskChunks:
    """The chunks behind the forward pass as tasks on the Dask cluster this track runs on.

    Used when the track is itself a Dask task (``fauna-usd batch``): a worker
    process may not start a process of its own, but it may give tasks to the
    cluster, so a worker whose own shots are done tracks the chunks of a long
    one. A chunk is run by whoever claims it first (an atomic file in a
    hidden folder of the shot, which a batch's workers share): when its
    forward pass is done, the track takes back the chunks no worker has
    started, one at a time from the latest, and runs them itself, then waits
    only for those running elsewhere,
    so it never waits on a task that is still queued (no deadlock when every
    worker runs a track).
    """

    def __init__(self, shot_dir: str, inputs: TrackInputs, options: TrackOptions):
        import uuid

        from distributed import get_client, get_worker

        self.client = get_client()
        here = get_worker().address
        #: The cluster's other workers: a chunk given to this one would wait for this track.
        self.others = [w for w in self.client.scheduler_info()["workers"] if w != here]
        import glob
        import shutil

        # The track holds the shot's lock: a claims folder already there is a killed track's.
        for stale in glob.glob(os.path.join(glob.escape(str(shot_dir)), ".backward-*")):
            shutil.rmtree(stale, ignore_errors=True)
        self.claims = os.path.join(str(shot_dir), f".backward-{uuid.uuid4().hex}")
        os.mkdir(self.claims)
        self.args = (str(shot_dir), inputs, options)
        self.futures: dict = {}
        #: The chunks' tasks as their workers timed them (:func:`fauna_usd.batch.timings.task_clock`).
        self.task_times: list = []

    def submit(self, chunk: Chunk, known: dict) -> None:
        self.futures[chunk] = self.client.submit(
            _dask_run, self.claims, *self.args, chunk, known, pure=False, workers=self.others
        )

    def take_back(self):
        """The latest chunk no worker has claimed yet, claimed here to run here; None: none left.

        One at a time, so a worker that comes free meanwhile claims the earliest ones."""
        for c in reversed(list(self.futures)):
            if _claim(self.claims, c):
                self.futures.pop(c).cancel()
                return c
        return None

    def results(self) -> dict:
        """Those the cluster's workers claimed: they are running or done (waits for them)."""
        if not self.futures:
            return {}
        out = {}
        for c, got in zip(self.futures, self.client.gather(list(self.futures.values()))):
            out[c] = None if got is None else got[:2]  # None: not run there (the track runs it)
            if got is not None:
                self.task_times.append(got[2])
        return out

    def close(self) -> None:
        import shutil

        for fut in self.futures.values():
            fut.cancel()
        shutil.rmtree(self.claims, ignore_errors=True)


def make_pool(shot_dir, inputs: TrackInputs, options: TrackOptions, chunks: list):
    """Where the chunks behind the topmost run: a :class:`BackwardPool` (a second process),
    :class:`DaskChunks` (inside a Dask worker), or None (all here)."""
    if not chunks or len(chunks) < 2 or options.jobs == 1 or options.solver is not None:
        return None
    if multiprocessing.current_process().daemon:
        try:
            from distributed import get_worker

            get_worker()
        except (ImportError, ValueError):
            return None  # another pool's process: all here
        pool = DaskChunks(shot_dir, inputs, options)
        if pool.others:
            return pool
        pool.close()  # a cluster of one worker: all here
        return None
    if pool_wanted(options, chunks):
        return BackwardPool(shot_dir, inputs, options)
    return None


def known_results(writer, chunk: Chunk, *, final: bool = False) -> dict | None:
    """The forward results ``chunk`` starts from; None while the forward pass has not written
    them all (``final``: it ended, what it did not write is not there)."""
    out = {}
    for f in chunk.needs:
        got = writer.read_frame(f)
        if got is None and not final:
            return None
        out[f] = got
    return out


def frame_results(results: dict) -> dict:
    """``{frame: FrameResult}`` of all chunks (:meth:`BackwardPool.results` or local runs)."""
    out: dict[int, FrameResult] = {}
    for frames, _ in results.values():
        out.update(frames)
    return out
