"""The local cluster's settings: spawned workers, their share of the cores, Dask kept quiet.

``fauna-usd batch`` without ``--scheduler`` starts a
:class:`distributed.LocalCluster` with :func:`local_cluster_config`. A
cluster a studio starts itself (``dask scheduler``, ``dask worker``) keeps
its own settings.
"""

from __future__ import annotations

import os

__all__ = ["QUIET_LOCAL_CLUSTER", "local_cluster_config", "worker_environment"]


#: Dask settings of the local cluster's scheduler, nannies and workers besides spawn and the
#: environment: no statistical profiler (it samples every task's stack 100 times a second for a
#: dashboard the local cluster does not start), and Dask's own event-loop health check and
#: system monitor at 0.5 s and 2 s instead of 20 ms and 0.5 s. Idle, with Dask's defaults a
#: worker took about 2.7% of a core and the client (scheduler, nannies) 4%; with these 0.8% and
#: 1.9% (benchmarks/BATCH_SPEED.md); a running track lost more to the profiler (its stack
#: sampled). The memory monitor that restarts a worker near its memory limit is kept.
QUIET_LOCAL_CLUSTER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.disk": False,
}


def local_cluster_config(workers: int) -> dict:
    """The Dask configuration the local cluster of ``workers`` processes starts with.

    Workers start by spawn (forking a process that holds an EGL context hangs), with
    :func:`worker_environment`, and :data:`QUIET_LOCAL_CLUSTER`.

    Parameters
    ----------
    workers : int
        Worker processes on this machine.

    Returns
    -------
    dict
        Dotted Dask configuration keys -> values, for ``dask.config.set``.
    """
    return {
        "distributed.worker.multiprocessing-method": "spawn",
        "distributed.nanny.pre-spawn-environ": worker_environment(workers),
        **QUIET_LOCAL_CLUSTER,
    }


def worker_environment(workers: int, cores: int | None = None) -> dict:
    """The environment a local worker process starts with: its share of the cores.

    Dask's own defaults (one BLAS/OpenMP thread a worker) are kept; added are the thread
    counts of OpenCV's parallel loops (``OPENCV_FOR_THREADS_NUM``: dense flow, image
    preparation) and of Mesa's llvmpipe rasteriser (``LP_NUM_THREADS``: the occlusion
    render), each ``cores // workers`` (at least 1). Without them every worker starts one
    thread a core for each, and ``workers`` processes oversubscribe the machine.

    Parameters
    ----------
    workers : int
        Worker processes on this machine.
    cores : int, optional
        CPU cores (default: ``os.cpu_count()``).

    Returns
    -------
    dict
        Variable name -> value, for ``distributed.nanny.pre-spawn-environ``.
    """
    import dask

    share = max(1, (cores or os.cpu_count() or 1) // max(1, workers))
    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    env.update({"OPENCV_FOR_THREADS_NUM": share, "LP_NUM_THREADS": share})
    return env
