"""The client side of a batch: the cluster, the tasks of every shot, progress, Ctrl-C.

A :class:`distributed.LocalCluster` of worker processes (one thread each,
started by spawn: forking a process that holds an EGL context hangs; no
dashboard; every socket on 127.0.0.1) unless a scheduler address is given.
Each worker first runs a probe (``Client.run``) that checks it imports the
same fauna_usd and sees every shot at its path. Then per shot a prepare
task (skip on rerun, split plan), the interval tasks of a split shot, and a
finish task (join, steps, record), all submitted at once; the client waits
on them with a short timeout, drawing the progress bar from the workers'
events meanwhile.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import time
import uuid
from pathlib import Path

from .local import local_cluster_config, worker_environment
from .plan import BatchOptions, ClusterError, ShotResult, one_line
from .record import read_record
from .tasks import PROBE_SOURCE, Prepared, finish_shot, prepare_shot, track_interval
from .timings import Timeline, process_cpu

__all__ = ["import_distributed", "run_batch", "worker_environment"]


def import_distributed():
    """The ``distributed`` module, or a :class:`ClusterError` saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise ClusterError(
            "fauna-usd batch needs Dask distributed, which is not installed: pip install fauna_usd[batch]"
        ) from None
    return distributed


def _probe_function():
    """The probe, defined outside any module so Dask sends it by value (:data:`PROBE_SOURCE`)."""
    ns = {"__name__": "fauna_batch_probe"}
    exec(PROBE_SOURCE, ns)  # noqa: S102  (our own constant source)
    return ns["probe"]


@contextlib.contextmanager
def _workers_ignore_ctrl_c():
    """Spawn worker processes that ignore SIGINT (a terminal's Ctrl-C reaches the whole process
    group): the client alone handles it, by closing the cluster."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def check_workers(client, shots: list, *, same_package: bool, timeline: Timeline | None = None) -> set:
    """Probe every worker; raise :class:`ClusterError` naming a worker that lacks fauna_usd or
    a shot. Returns the shots no worker sees (they fail alone). ``timeline`` gets the workers'
    addresses."""
    from .. import __version__

    here = os.path.dirname(os.path.abspath(__import__("fauna_usd").__file__))
    found = client.run(_probe_function(), shots)
    if not found:
        raise ClusterError("the cluster has no workers")
    if timeline is not None:
        timeline.workers.extend(a for a in sorted(found) if a not in timeline.workers)
    problems = []
    for addr, info in sorted(found.items()):
        who = f"worker {addr} (host {info.get('host')}, {info.get('python')})"
        if "error" in info:
            problems.append(
                f"{who} cannot import fauna_usd ({info['error']}); install it on "
                "every worker: pip install fauna_usd[batch]"
            )
        elif info.get("version") != __version__:
            problems.append(
                f"{who} has fauna_usd {info.get('version')}, this client "
                f"{__version__}; install the same version on every worker"
            )
        elif same_package and info.get("package") != here:
            problems.append(f"{who} imports fauna_usd from {info.get('package')}, this client from {here}")
    if problems:
        raise ClusterError(problems[0] + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
    nowhere = set.intersection(*(set(i["missing"]) for i in found.values()))
    for addr, info in sorted(found.items()):
        lack = [s for s in info["missing"] if s not in nowhere]
        if lack:
            raise ClusterError(
                f"worker {addr} (host {info.get('host')}) does not see shot {lack[0]}"
                f"{f' (and {len(lack) - 1} more)' if len(lack) > 1 else ''}, which "
                "other workers see: the shots must be on a filesystem every "
                "worker mounts at the same path"
            )
    return nowhere


class _Progress:
    """Frames done per shot and interval, from the workers' events (any thread)."""

    def __init__(self, estimate: dict):
        self.lock = threading.Lock()
        self.estimate = dict(estimate)  # shot -> frames (before its first event)
        self.parts: dict = {}  # (shot, part) -> (done, total)
        self.final: dict = {}  # shot -> frames done when finished

    def event(self, ev) -> None:
        _, msg = ev
        with self.lock:
            key = (msg["shot"], msg["part"])
            self.parts[key] = (msg["done"], msg["total"] or self.parts.get(key, (0, 0))[1])

    def finish(self, shot: str, frames: int) -> None:
        with self.lock:
            self.final[shot] = frames

    def totals(self) -> tuple:
        with self.lock:
            done = total = 0
            for shot, est in self.estimate.items():
                if shot in self.final:
                    done += self.final[shot]
                    total += self.final[shot]
                    continue
                parts = [v for (s, _), v in self.parts.items() if s == shot]
                done += sum(d for d, _ in parts)
                total += max(sum(t for _, t in parts), est) if parts else est
            return done, total


def run_batch(
    shots: list,
    options: BatchOptions,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress=None,
    on_cluster=None,
    timeline: Timeline | None = None,
) -> tuple:
    """Run ``options.steps`` on every shot on a Dask cluster.

    Parameters
    ----------
    shots : list of str or Path
        Shot folders (or their shot.usda), made absolute: workers elsewhere
        find them at the same path on a shared filesystem.
    options : BatchOptions
    workers : int, optional
        Worker processes of the local cluster (default: the CPU count, at
        most one per task that can run at once). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).
    progress : callable, optional
        ``progress(done, total, extra)``, frames of all shots.
    on_cluster : callable, optional
        Called with the client once it is connected (tests).
    timeline : Timeline, optional
        Filled with where the wall time went: cluster start, every task on
        its worker (wall and CPU seconds), the last result, the shutdown.

    Returns
    -------
    results : list of ShotResult
        In the order of ``shots``.
    interrupted : bool
        Whether Ctrl-C stopped the batch (unfinished shots are "interrupted").

    Raises
    ------
    ClusterError
        When Dask is missing, the cluster cannot be reached, or a worker
        lacks fauna_usd or a shot.
    """
    distributed = import_distributed()
    paths = []
    for s in shots:
        p = Path(s).resolve()
        p = p.parent if p.suffix == ".usda" else p
        if str(p) not in paths:
            paths.append(str(p))
    topic = f"fauna-batch-{uuid.uuid4().hex[:12]}"
    t_start = time.time()
    timeline = Timeline() if timeline is None else timeline
    timeline.mark("start", t_start)
    cpu0 = process_cpu()
    cluster = None
    results = {p: None for p in paths}
    interrupted = False
    try:
        if scheduler:
            try:
                client = distributed.Client(scheduler, timeout=15, set_as_default=False)
            except OSError as exc:
                raise ClusterError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
            try:
                client.wait_for_workers(1, timeout=60)
            except (TimeoutError, OSError):
                client.close()
                raise ClusterError(
                    f"the Dask scheduler at {scheduler} has no worker (none joined "
                    f"within 60 s): start some with `dask worker {scheduler} "
                    "--nthreads 1`"
                ) from None
        else:
            n = workers or os.cpu_count() or 1
            if not options.split:  # one task a shot can run at once
                n = min(n, len(paths))
            n = max(1, n)
            import dask

            with dask.config.set(local_cluster_config(n)), _workers_ignore_ctrl_c():
                cluster = distributed.LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            client = distributed.Client(cluster, set_as_default=False)
        timeline.mark("cluster")
        try:
            if on_cluster is not None:
                on_cluster(client)
            nthreads = sum(client.nthreads().values())
            options = options.replace(topic=topic, parts=options.parts or max(2, nthreads))
            nowhere = check_workers(client, paths, same_package=cluster is not None, timeline=timeline)
            timeline.mark("probed")
            for p in nowhere:
                results[p] = ShotResult(p, "failed", f"{p}: no shot here (expected a folder with shot.usda)")
            todo = [p for p in paths if results[p] is None]
            bar = _Progress({p: 0 for p in todo})
            client.subscribe_topic(topic, bar.event)
            interrupted = _drive(distributed, client, todo, options, bar, results, progress, timeline)
            timeline.mark("results")
            if not interrupted:
                with contextlib.suppress(Exception):  # only the timings would lack it
                    timeline.cpu.update(client.run(process_cpu))
        finally:
            if interrupted:
                _quiet_shutdown()
            if interrupted and cluster is not None:
                _stop_workers(cluster)
            client.close(timeout=10)
    except KeyboardInterrupt:
        interrupted = True
        _quiet_shutdown()
    finally:
        if cluster is not None:
            if interrupted:
                _stop_workers(cluster)
            try:
                cluster.close(timeout=10)
            except Exception:  # noqa: BLE001  (closing after Ctrl-C: nothing left to save)
                pass
    timeline.mark("closed")
    timeline.cpu["client"] = process_cpu() - cpu0
    out = [results[p] or _unreported(p, t_start) for p in paths]
    return out, interrupted


def _quiet_shutdown() -> None:
    """After Ctrl-C, Dask's and tornado's loggers report the connections the shutdown closes
    (``CommClosedError`` with a traceback): expected then, so they are silenced for the rest of
    the run; the batch prints its own one line."""
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _stop_workers(cluster) -> None:
    """End the local workers now (Ctrl-C): a running track stops at once, its last checkpoint
    kept (closing the cluster alone would wait for the running tasks)."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(nanny, "pid", None)
        if pid:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGTERM)


def _unreported(shot: str, since: float) -> ShotResult:
    """A shot whose result did not reach the client (Ctrl-C): finished if its record says so."""
    rec = read_record(shot)
    if rec and float(rec.get("finished", 0)) >= since:
        return ShotResult(
            shot, "ok", "finished (reported by its record after Ctrl-C)", frames=int(rec.get("frames", 0))
        )
    return ShotResult(
        shot, "interrupted", "interrupted; its last checkpoint is kept and the next batch resumes it"
    )


#: Priority of the prepare tasks: above every track (whose priority is its frame count), so
#: every shot is planned, and its frames known, before the first long track takes a worker.
PREPARE_PRIORITY = 1 << 40


def _drive(
    distributed,
    client,
    shots: list,
    options: BatchOptions,
    bar: _Progress,
    results: dict,
    progress,
    timeline: Timeline,
) -> bool:
    """Submit every shot's tasks and collect their results; True when Ctrl-C stopped it.

    The prepare tasks go first (:data:`PREPARE_PRIORITY`, quick: they open the shot); once
    every shot is prepared, the tracks are submitted longest first, each with its frame
    count as priority: a free worker takes the longest shot waiting, so a long shot given
    last on the command line does not start last and run alone at the end.
    """
    kinds = {}
    for shot in shots:
        fut = client.submit(
            prepare_shot,
            shot,
            options,
            pure=False,
            key=f"prepare-{Path(shot).name}-{uuid.uuid4().hex[:8]}",
            priority=PREPARE_PRIORITY,
        )
        kinds[fut] = ("prepare", shot)
    pending = set(kinds)
    woken = threading.Event()  # set by every future when it ends
    for fut in pending:
        fut.add_done_callback(lambda _: woken.set())
    held = []  # (shot, Prepared or exception) until every shot is prepared
    try:
        while pending:
            # Wake at the next result (a free worker may be waiting for the task it unlocks),
            # or after 0.2 s to draw the progress bar.
            woken.wait(0.2)
            woken.clear()
            done = {f for f in pending if f.done()}
            pending -= done
            for fut in done:
                kind, shot = kinds.pop(fut)
                try:
                    value = fut.result()
                except Exception as exc:  # noqa: BLE001  (a worker died: KilledWorker ...)
                    value = exc
                if kind == "prepare":
                    timeline.add([getattr(value, "timing", None)])
                    held.append((shot, value))
                else:
                    if isinstance(value, BaseException):
                        value = ShotResult(shot, "failed", one_line(value))
                    timeline.add(value.tasks)
                    results[shot] = value
                    bar.finish(shot, value.frames if value.status == "ok" else 0)
            if held and not any(k == "prepare" for k, _ in kinds.values()):
                held.sort(key=lambda sv: -getattr(sv[1], "frames", 0))
                for shot, value in held:
                    more = _after_prepare(client, shot, value, options, bar, results, kinds)
                    for f in more:
                        f.add_done_callback(lambda _: woken.set())
                    pending |= more
                held = []
            if progress is not None:
                d, t = bar.totals()
                finished = sum(r is not None for r in results.values())
                progress(d, t, f"{finished}/{len(results)} shots")
    except KeyboardInterrupt:
        client.cancel(list(kinds), force=True)
        return True
    return False


def _after_prepare(
    client, shot: str, value, options: BatchOptions, bar: _Progress, results: dict, kinds: dict
) -> set:
    """Submit the rest of a prepared shot's tasks; record it when it is skipped or failed."""
    if isinstance(value, BaseException):
        value = Prepared(shot, "failed", one_line(value))
    if value.status != "run":
        results[shot] = ShotResult(shot, "skipped" if value.status == "skip" else "failed", value.message)
        bar.finish(shot, 0)
        return set()
    name = Path(shot).name
    bar.estimate[shot] = value.frames if "track" in options.steps else 0
    parts = [
        client.submit(
            track_interval,
            shot,
            a,
            b,
            scratch,
            options,
            pure=False,
            key=f"track-{name}-{a}-{b}-{uuid.uuid4().hex[:8]}",
            priority=b - a + 1,  # the longest waiting interval first: the batch ends sooner
        )
        for a, b, scratch in value.intervals
    ]
    fut = client.submit(
        finish_shot,
        shot,
        options,
        value,
        *parts,
        pure=False,
        key=f"finish-{name}-{uuid.uuid4().hex[:8]}",
        priority=value.frames,  # unsplit: the longest shot waiting first; split: its join
    )
    kinds[fut] = ("finish", shot)
    return {fut}
