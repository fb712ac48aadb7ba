#!/usr/bin/env python3
"""Four sample shots tracked by ``fauna-usd batch`` on two workers against one after the other.

Usage::

    python benchmarks/batch_speed.py [--repeat 2] [--workers 2]

Copies the samples (dancer, playground, quadruped and a second quadruped:
278 frames) into a temporary folder, then, in each round, times
``fauna-usd track`` on each copy one after the other and ``fauna-usd batch``
of all four on a local cluster of ``--workers`` processes (fresh copies
each time, the CLI as subprocesses: process and cluster start-up count on
both sides; which goes first alternates from round to round). Prints both wall times and their ratio, and the machine's load
average: on a machine shared with other work the ratio falls short of what
an idle one gives.
"""

from __future__ import annotations

import argparse
import os
import platform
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


def _cli(*args, cwd) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "fauna_usd", *map(str, args)], cwd=cwd, capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise SystemExit(f"fauna-usd {' '.join(map(str, args))} failed:\n{proc.stdout}\n{proc.stderr}")
    return time.perf_counter() - t0


def _copies(folder: Path) -> list:
    folder.mkdir(parents=True)
    out = []
    for sample, name in SHOTS:
        shutil.copytree(ROOT / "sample_stages" / sample, folder / name)
        out.append(name)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=2, help="rounds (default 2)")
    p.add_argument("--workers", type=int, default=2, help="batch workers (default 2)")
    p.add_argument("--split", action="store_true", help="batch with --split (long shots cut at keys)")
    a = p.parse_args(argv)
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; shots: {', '.join(n for _, n in SHOTS)}"
        f"{'; batch --split' if a.split else ''}"
    )
    ratios, seqs, pars = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(a.repeat):
            load0 = os.getloadavg()[0]
            seq_dir, par_dir = Path(tmp) / f"seq{k}", Path(tmp) / f"par{k}"
            names = _copies(seq_dir)
            _copies(par_dir)
            # Alternate which runs first: the load of a shared machine drifts within a round.
            for which in ("seq", "par") if k % 2 == 0 else ("par", "seq"):
                if which == "seq":
                    seq = sum(_cli("track", n, cwd=seq_dir) for n in names)
                else:
                    par = _cli(
                        "batch",
                        *names,
                        "--workers",
                        a.workers,
                        *(["--split"] if a.split else []),
                        cwd=par_dir,
                    )
            for n in names:  # the same results as one after the other
                if (par_dir / n / "solve.usda").read_bytes() != (seq_dir / n / "solve.usda").read_bytes():
                    raise SystemExit(f"{n}: the batch's solve.usda differs from fauna-usd track's")
            ratios.append(seq / par)
            seqs.append(seq)
            pars.append(par)
            print(
                f"round {k + 1}: one after the other {seq:6.1f} s, batch on {a.workers} workers "
                f"{par:6.1f} s: {seq / par:.2f}x  (load average {load0:.1f} -> "
                f"{os.getloadavg()[0]:.1f})"
            )
    print(f"ratio: {', '.join(f'{r:.2f}x' for r in ratios)}; overall {sum(seqs) / sum(pars):.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
