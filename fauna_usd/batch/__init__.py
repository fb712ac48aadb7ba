"""Many shots at once on Dask distributed (``fauna-usd batch``).

- :mod:`fauna_usd.batch.plan`: steps, options, split frames and intervals (pure).
- :mod:`fauna_usd.batch.record`: the record of a shot's last batch; skip on rerun.
- :mod:`fauna_usd.batch.tasks`: what the workers run (never raises: one-line errors).
- :mod:`fauna_usd.batch.run`: the client: cluster, probe, tasks, progress, Ctrl-C.
- :mod:`fauna_usd.batch.local`: the local cluster's settings (spawn, cores, Dask kept quiet).
- :mod:`fauna_usd.batch.timings`: where a batch's wall time went (``--timings``).

Importing this package loads neither Dask nor USD; :func:`run_batch` imports
Dask and says how to install it when it is missing.
"""

from .plan import STEPS, BatchOptions, ClusterError, ShotResult, parse_steps
from .run import run_batch

__all__ = ["STEPS", "BatchOptions", "ClusterError", "ShotResult", "parse_steps", "run_batch"]
