"""Run the steps of many shots at once on Dask: a local cluster by default, or a studio's.

  fauna-usd batch SHOT [SHOT ...] [--steps track,filter,export,preview] [--workers N]
                         [--scheduler ADDR] [--one-way] [--split] [--timings]

  fauna-usd batch shots/sh010 --steps track --workers 1 --occlusion analytic
  fauna-usd batch shots/sh010 --steps track,filter,export --filter mean:3 --workers 1
  fauna-usd batch shots/sh010 --steps track --split --workers 2   # split, tracked apart

Each shot's steps run as tasks on Dask distributed workers: a local cluster
of N worker processes (one thread each; default: one per CPU) or the
scheduler at ADDR (`dask scheduler`, then `dask worker ADDR --nthreads 1`
on each machine). Every worker needs fauna_usd installed and every shot at
the same path (a shared filesystem); the batch checks both first and says
which worker lacks what. Steps: track (incremental, like fauna-usd track),
filter (--filter KIND:VALUE into solve.usda), export (SHOT/export/NAME_skel.usda
and NAME.bvh; the filtered curves after filter), preview (SHOT/preview).

A shot that fails (unreadable plates, a corrupt layer) fails alone: its
one-line error is in the summary table and the batch exits 1 after the
others finished. A rerun skips every shot whose layers, plates, steps and
options did not change since its last successful batch (and whose
solve.usda nobody rewrote since). The track is fauna-usd track's default,
the two-way track; --one-way runs the fast one-way track. --split cuts a
long shot at frames where every segment and the root are keyed and every
snake has user points (the tracker carries nothing across them; with
--one-way, every snake started by then) into intervals tracked in
parallel, joined into solve.usda: the same values as one whole track (a
two-way track's backward pass starts afresh at those frames too).
Ctrl-C stops the batch: finished shots are intact; a shot stopped mid-track
keeps its last checkpoint, and the next batch (or `fauna-usd track --resume
SHOT`) resumes it with the result of an uninterrupted track.
--timings prints, after the table, where the wall time went: the cluster's
start, every task on its worker (wall and CPU seconds), how long each
worker sat idle with nothing left to take, and the shutdown.
"""

from __future__ import annotations

import sys

from ._common import MAX_FRAME, Progress, parser, path_text, positive_int


def _table(results) -> str:
    from pathlib import Path

    rows = [("shot", "frames", "fps", "result")]
    for r in results:
        fps = r.fps
        result = r.status if not r.message else f"{r.status}: {r.message}"
        if r.status == "skipped":
            result = r.message
        rows.append((Path(r.shot).name, str(r.frames), "-" if fps is None else f"{fps:.1f}", result))
    w0 = max(len(r[0]) for r in rows)
    return "\n".join(f"{a:<{w0}}  {b:>6}  {c:>6}  {d}" for a, b, c, d in rows)


def _progress():
    """A progress bar over the frames of all shots, started (and timed) once the first shot's
    frames are known."""
    bar = None

    def show(done: int, total: int, extra: str = "") -> None:
        nonlocal bar
        if not total:
            return
        if bar is None:
            bar = Progress("batch")
        bar(done, total, extra)

    return show


def main(argv=None) -> int:
    from ..batch import BatchOptions, parse_steps, run_batch
    from ..batch.plan import parse_filter
    from ..batch.timings import Timeline

    p = parser(__name__, __doc__)
    p.add_argument(
        "shots", nargs="+", type=path_text, metavar="SHOT", help="shot folders (or their shot.usda)"
    )
    p.add_argument(
        "--steps",
        type=path_text,
        default="track",
        metavar="track,filter,export,preview",
        help="steps to run on each shot, in this order (default: track)",
    )
    p.add_argument(
        "--workers",
        type=positive_int(max=1024),
        metavar="N",
        help="worker processes of the local cluster (default: one per CPU)",
    )
    p.add_argument(
        "--scheduler",
        type=path_text,
        metavar="ADDR",
        help="a running Dask scheduler (tcp://host:8786) instead of a local cluster",
    )
    p.add_argument(
        "--one-way",
        action="store_true",
        help="the fast one-way track (as fauna-usd track --one-way; default: two-way)",
    )
    p.add_argument(
        "--split",
        action="store_true",
        help="track a long shot as intervals in parallel, cut at its clean split frames "
        "(the same values as one whole track)",
    )
    p.add_argument(
        "--occlusion",
        choices=("egl", "analytic", "none"),
        default="egl",
        help="the track's visibility method (as fauna-usd track; default egl)",
    )
    p.add_argument(
        "--filter",
        type=path_text,
        default="mean:3",
        metavar="KIND:VALUE",
        help="the filter step: mean:K, gaussian:SIGMA or savgol:W,P (default mean:3)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=positive_int(max=MAX_FRAME),
        default=10,
        metavar="N",
        help="the track checkpoints every N frames (default 10)",
    )
    p.add_argument(
        "--timings",
        action="store_true",
        help="print where the wall time went (cluster start, tasks per worker, idle, shutdown)",
    )
    a = p.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        p.error(f"--workers must be at least 1, got {a.workers}")
    parse_filter(a.filter)
    options = BatchOptions(
        steps=parse_steps(a.steps),
        occlusion=a.occlusion,
        checkpoint_every=a.checkpoint_every,
        filter=a.filter,
        one_way=a.one_way,
        split=a.split,
    )
    timeline = Timeline()
    results, interrupted = run_batch(
        a.shots, options, workers=a.workers, scheduler=a.scheduler, progress=_progress(), timeline=timeline
    )
    print(_table(results))
    if a.timings:
        print("\n".join(["", *timeline.lines()]))
    failed = sum(r.status == "failed" for r in results)
    if interrupted:
        print(
            "fauna-usd batch: interrupted; finished shots are intact, a rerun continues the others",
            file=sys.stderr,
        )
        return 130
    if failed:
        print(f"{failed} of {len(results)} shots failed", file=sys.stderr)
    return 1 if failed else 0
