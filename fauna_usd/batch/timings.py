"""Where a batch's wall time goes: cluster start, each task on each worker, idle workers, shutdown.

The workers time every task they run (:func:`task_clock`: wall clock and the
worker process's CPU time, user + system, seconds) and send the times back
inside the task's result; the client adds its own marks (cluster started,
workers probed, last result, cluster closed) and prints the breakdown
(:meth:`Timeline.lines`, ``fauna-usd batch --timings``). Pure Python.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["TaskTime", "Timeline", "process_cpu", "task_clock"]


@dataclass
class TaskTime:
    """One task as its worker ran it.

    Attributes
    ----------
    kind : str
        ``"prepare"``, ``"track"`` (an interval of a split shot), ``"backward"``
        (a chunk of a two-way track's backward pass, ``part`` its frames from
        the highest down, run for a track on another worker) or ``"finish"``
        (a whole shot's steps, or the join of a split one).
    shot : str
        The shot folder's name.
    part : str
        ``"FIRST-LAST"`` frames of an interval; empty otherwise.
    worker : str
        Dask address of the worker (``"pid N"`` off a worker).
    started, ended : float
        Wall clock, seconds since the epoch (``time.time()``).
    cpu : float
        CPU time (user + system) of the worker's process while the task ran,
        seconds: every thread of the process (OpenCV's, llvmpipe's, the plate
        read-ahead), and other tasks' too on a worker with several threads.
    """

    kind: str
    shot: str
    part: str = ""
    worker: str = ""
    started: float = 0.0
    ended: float = 0.0
    cpu: float = 0.0

    @property
    def wall(self) -> float:
        return self.ended - self.started


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


@contextlib.contextmanager
def task_clock(kind: str, shot: str, part: str = ""):
    """Time the body as one task of ``shot``: yields a :class:`TaskTime`, filled in on exit.

    Examples
    --------
    >>> with task_clock("prepare", "/shots/sh010") as t:
    ...     pass
    >>> t.kind, t.shot, t.ended >= t.started
    ('prepare', 'sh010', True)
    """
    t = TaskTime(kind, Path(shot).name, part, _worker_name(), time.time())
    c0 = process_cpu()
    try:
        yield t
    finally:
        t.ended, t.cpu = time.time(), process_cpu() - c0


def process_cpu() -> float:
    """CPU time of this process since it started, user + system, seconds (all its threads)."""
    tms = os.times()
    return tms.user + tms.system


@dataclass
class Timeline:
    """The client's record of one batch (what ``--timings`` prints).

    Attributes
    ----------
    marks : dict
        Name -> wall clock (``time.time()``): ``"start"`` (run_batch called),
        ``"cluster"`` (the cluster is up and the client connected), ``"probed"``
        (every worker checked), ``"results"`` (the last result arrived),
        ``"closed"`` (client and cluster closed).
    workers : list of str
        Addresses of the workers the probe found.
    tasks : list of TaskTime
    cpu : dict
        CPU seconds (user + system): ``"client"``, the client's process from
        the start to the close (with a local cluster: the scheduler and the
        nannies too); each worker address, its process from its start to the
        last result (its imports, Dask's own work, its tasks).
    """

    marks: dict = field(default_factory=dict)
    workers: list = field(default_factory=list)
    tasks: list = field(default_factory=list)
    cpu: dict = field(default_factory=dict)

    def mark(self, name: str, when: float | None = None) -> None:
        self.marks[name] = time.time() if when is None else float(when)

    def add(self, tasks) -> None:
        """Add the :class:`TaskTime` objects of ``tasks`` (None entries are skipped)."""
        self.tasks.extend(t for t in tasks if t is not None)

    def worker_spans(self) -> dict:
        """Per worker: ``(busy, cpu, idle_before, idle_between, idle_after)`` seconds.

        ``idle_before``: from the cluster being up to its first task;
        ``idle_between``: gaps between its tasks; ``idle_after``: from its
        last task to the batch's last result (its queue was empty while others
        still ran).
        """
        up = self.marks.get("cluster", self.marks.get("start", 0.0))
        last = self.marks.get("results", max((t.ended for t in self.tasks), default=up))
        out = {}
        for w in sorted(set(self.workers) | {t.worker for t in self.tasks}):
            mine = sorted((t for t in self.tasks if t.worker == w), key=lambda t: t.started)
            if not mine:
                out[w] = (0.0, 0.0, max(0.0, last - up), 0.0, 0.0)
                continue
            busy = sum(t.wall for t in mine)
            between = sum(max(0.0, b.started - a.ended) for a, b in zip(mine, mine[1:]))
            out[w] = (
                busy,
                sum(t.cpu for t in mine),
                max(0.0, mine[0].started - up),
                between,
                max(0.0, last - max(t.ended for t in mine)),
            )
        return out

    def lines(self) -> list:
        """The breakdown as text lines (seconds; times of day relative to ``"start"``)."""
        m = self.marks
        t0 = m.get("start", min((t.started for t in self.tasks), default=0.0))

        def at(x):
            return f"{x - t0:6.2f}"

        out = ["timings (seconds; t = 0 when the batch started):"]
        if "cluster" in m:
            out.append(f"  cluster started, client connected at  {m['cluster'] - t0:6.2f}")
        if "probed" in m:
            out.append(f"  workers probed at                     {m['probed'] - t0:6.2f}")
        for w, (busy, cpu, before, between, after) in self.worker_spans().items():
            whole = f"; process cpu {self.cpu[w]:.2f}" if w in self.cpu else ""
            out.append(
                f"  worker {w}: busy {busy:.2f} (cpu {cpu:.2f}{whole}), idle {before:.2f} before "
                f"its first task, {between:.2f} between tasks, {after:.2f} after its last"
            )
            for t in sorted((t for t in self.tasks if t.worker == w), key=lambda t: t.started):
                what = f"{t.kind} {t.shot}" + (f" {t.part}" if t.part else "")
                out.append(f"    {at(t.started)} .. {at(t.ended)}  {t.wall:6.2f} (cpu {t.cpu:6.2f})  {what}")
        if "results" in m:
            out.append(f"  last result at                        {m['results'] - t0:6.2f}")
        if "closed" in m and "results" in m:
            out.append(f"  shutdown (client and cluster closed)  {m['closed'] - m['results']:6.2f}")
        if "closed" in m:
            out.append(f"  total                                 {m['closed'] - t0:6.2f}")
        if "client" in self.cpu:
            out.append(f"  client process cpu                    {self.cpu['client']:6.2f}")
        return out
