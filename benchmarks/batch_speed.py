#!/usr/bin/env python3
"""Four sample shots tracked by ``fauna-usd batch`` on two workers against one after the other.

Usage::

    python benchmarks/batch_speed.py [--repeat 2] [--workers 2] [--split]
                                     [--baseline-tree DIR]

Copies the samples (dancer, playground, quadruped and a second quadruped:
278 frames) into a temporary folder, then, in each round, times
``fauna-usd track`` on each copy one after the other (its default, whose
two-way backward pass runs partly on a second process, and with ``--jobs 1``,
all in one process as a batch worker's task runs it) and ``fauna-usd batch``
of all four on a local cluster of ``--workers`` processes (fresh copies
each time, the CLI as subprocesses: process and cluster start-up count on
both sides; the order of the contenders rotates from round to round, since
the load of a shared machine drifts). ``--baseline-tree DIR`` adds, in every
round, the batch of another checkout (``PYTHONPATH=DIR``, e.g. main before a
change), measured the same way: a before/after ratio from the same run.

Printed per round: the wall time of each contender, its CPU time (user +
system of the process and its children, seconds) and CPU / wall (how many
cores it kept busy), the ratio to one after the other, and the load average
before and after; then each batch's own breakdown (``fauna-usd batch
--timings``: cluster start, every task on its worker with its CPU time,
idle workers, shutdown) and the ratios overall. On a machine shared with
other work the ratio falls short of what an idle one gives.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHOTS = [
    ("dancer", "dancer"),
    ("playground", "playground"),
    ("quadruped", "quadruped"),
    ("quadruped", "quadruped2"),
]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _cli(*args, cwd, tree: Path) -> tuple:
    """Run ``fauna-usd ARGS`` from ``tree``: (wall s, CPU s of it and its children, stdout)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    c0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "fauna_usd", *map(str, args)], cwd=cwd, capture_output=True, text=True, env=env
    )
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if proc.returncode != 0:
        raise SystemExit(f"fauna-usd {' '.join(map(str, args))} failed:\n{proc.stdout}\n{proc.stderr}")
    return wall, cpu, proc.stdout


def _copies(folder: Path) -> list:
    folder.mkdir(parents=True)
    out = []
    for sample, name in SHOTS:
        shutil.copytree(ROOT / "sample_stages" / sample, folder / name)
        out.append(name)
    return out


def _has_timings(tree: Path, cwd: str) -> bool:
    """Whether ``fauna-usd batch`` of ``tree`` has ``--timings`` (run outside any tree: ``-m``
    puts the working directory first on the path)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(
        [sys.executable, "-m", "fauna_usd", "batch", "--help"],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
    )
    return "--timings" in out.stdout


def _load() -> float:
    return os.getloadavg()[0]


#: A fixed amount of pure-Python and small-numpy work, like a track's per-frame mix.
_SPIN = (
    "import numpy as np, time\n"
    "t = time.perf_counter()\n"
    "a = np.ones((3, 3))\n"
    "for k in range(300_000):\n"
    "    a = a @ np.eye(3) if k % 3 == 0 else a\n"
    "print(time.perf_counter() - t)\n"
)


def _parallel_ceiling(n: int) -> tuple:
    """Wall seconds of a fixed CPU-bound job alone, then of ``n`` copies at once (the last to
    end; each the best of three tries).

    ``n`` processes do ``n * alone / together`` times the work of one: ``n`` on ``n`` free,
    independent cores; less when virtual cores share a physical one or other work runs. No
    batch of ``n`` workers beats it.
    """

    def run(k):
        procs = [
            subprocess.Popen([sys.executable, "-c", _SPIN], stdout=subprocess.PIPE, text=True)
            for _ in range(k)
        ]
        return [float(p.communicate()[0]) for p in procs]

    alone = min(run(1)[0] for _ in range(3))  # the least disturbed of three tries
    together = min(max(run(n)) for _ in range(3))
    return alone, together


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=2, help="rounds (default 2)")
    p.add_argument("--workers", type=int, default=2, help="batch workers (default 2)")
    p.add_argument("--split", action="store_true", help="batch with --split (long shots cut at keys)")
    p.add_argument(
        "--baseline-tree",
        type=Path,
        metavar="DIR",
        help="also time the batch of this checkout in every round (before/after a change)",
    )
    a = p.parse_args(argv)
    sys.stdout.reconfigure(line_buffering=True)
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; shots: {', '.join(n for _, n in SHOTS)}"
        f"{'; batch --split' if a.split else ''}; this tree {ROOT}"
        + (f"; baseline tree {a.baseline_tree.resolve()}" if a.baseline_tree else "")
    )
    load0 = _load()
    alone, together = _parallel_ceiling(a.workers)
    print(
        f"parallel ceiling: a CPU-bound job takes {alone:.2f} s alone, {together:.2f} s as one of "
        f"{a.workers} at once: {a.workers} processes do {a.workers * alone / together:.2f}x the work "
        f"of one (load {load0:.2f} -> {_load():.2f})"
    )
    contenders = {"seq": ROOT, "seq1": ROOT, "batch": ROOT}
    if a.baseline_tree:
        contenders["base"] = a.baseline_tree.resolve()
    labels = {
        "seq": "one after the other",
        "seq1": "one after the other, --jobs 1",
        "batch": "batch (this tree)",
        "base": "batch (baseline)",
    }
    walls = {k: [] for k in contenders}
    cpus = {k: [] for k in contenders}
    with tempfile.TemporaryDirectory() as tmp:
        timings = {name: _has_timings(tree, tmp) for name, tree in contenders.items() if name != "seq"}
        for k in range(a.repeat):
            order = list(contenders)
            order = order[k % len(order) :] + order[: k % len(order)]
            print(f"round {k + 1} (order: {', '.join(order)}):")
            reports = {}
            dirs = {}
            for which in order:
                folder = Path(tmp) / f"{which}{k}"
                names = _copies(folder)
                dirs[which] = folder
                load0 = _load()
                tree = contenders[which]
                if which in ("seq", "seq1"):
                    wall = cpu = 0.0
                    per = []
                    jobs = ["--jobs", "1"] if which == "seq1" else []
                    for n in names:
                        w, c, _ = _cli("track", n, *jobs, cwd=folder, tree=tree)
                        wall, cpu = wall + w, cpu + c
                        per.append(f"{n} {w:.1f} s (cpu {c:.1f})")
                    extra = "; ".join(per)
                else:
                    args = ["batch", *names, "--workers", a.workers, *(["--split"] if a.split else [])]
                    wall, cpu, out = _cli(
                        *args, *(["--timings"] if timings[which] else []), cwd=folder, tree=tree
                    )
                    reports[which] = out[out.find("timings (") :] if "timings (" in out else ""
                    extra = ""
                walls[which].append(wall)
                cpus[which].append(cpu)
                print(
                    f"  {labels[which]:<20} {wall:6.1f} s, cpu {cpu:6.1f} s ({cpu / wall:.2f} cores)"
                    f"  load {load0:.2f} -> {_load():.2f}" + (f"\n    {extra}" if extra else "")
                )
            for which in contenders:  # the same results as one after the other (this tree's)
                if which == "seq":
                    continue
                for n in names:
                    got = (dirs[which] / n / "solve.usda").read_bytes()
                    if got == (dirs["seq"] / n / "solve.usda").read_bytes():
                        continue
                    if which == "batch":
                        raise SystemExit(f"{n}: {labels[which]}'s solve.usda differs from fauna-usd track's")
                    print(
                        f"  {n}: the baseline tree tracks it differently (its solve.usda is not this tree's)"
                    )
            for ref in ("seq", "seq1"):
                print(
                    f"  ratio to {labels[ref]}: "
                    + ", ".join(
                        f"{labels[w]} {walls[ref][-1] / walls[w][-1]:.2f}x"
                        for w in contenders
                        if not w.startswith("seq")
                    )
                )
            print("  this tree's batch and --jobs 1: solve.usda identical to one after the other")
            for which, text in reports.items():
                if text:
                    print(f"  {labels[which]} " + text.rstrip().replace("\n", "\n  "))
    print("overall (sum of one after the other's wall times / sum of the batch's):")
    for ref in ("seq", "seq1"):
        for w in contenders:
            if w.startswith("seq"):
                continue
            per = ", ".join(f"{s / b:.2f}x" for s, b in zip(walls[ref], walls[w]))
            print(
                f"  {labels[w]} against {labels[ref]}: {per}; overall {sum(walls[ref]) / sum(walls[w]):.2f}x"
            )
    if "base" in contenders:
        per = ", ".join(f"{b / t:.2f}x" for b, t in zip(walls["base"], walls["batch"]))
        print(
            f"  this tree's batch against the baseline's: {per}; overall "
            f"{sum(walls['base']) / sum(walls['batch']):.2f}x"
        )
    print(f"  cpu / wall of one after the other: {sum(cpus['seq']) / sum(walls['seq']):.2f} cores")
    for w in contenders:  # what the batch costs beyond the tracks: cluster, imports, Dask
        if not w.startswith("seq"):
            print(
                f"  cpu of {labels[w]} / cpu of one after the other: "
                f"{sum(cpus[w]) / sum(cpus['seq']):.2f} ({sum(cpus[w]):.1f} s / {sum(cpus['seq']):.1f} s)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
