#!/usr/bin/env python3
"""Accuracy and speed of the tracker on the bundled samples; writes BENCHMARKS.md.

Usage::

    python benchmarks/samples_accuracy.py [--out benchmarks/BENCHMARKS.md] [--only dancer]

For each sample of ``sample_stages/`` (tracked in a temporary copy): the
track with default options against key-pose interpolation alone (the
baseline measured in the same run), as mean per-joint position error (mm),
angle error (degrees) and 2D joint error (pixels), plus frames per second
and milliseconds per stage. Prints the table and writes it as Markdown.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ("dancer", "playground", "quadruped")
#: Function evaluations allowed to least_squares per frame (its default, 100 per parameter,
#: lets a frame run for minutes on a 31-segment model).
MAX_NFEV = 50


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def least_squares_solver(*args, **kwargs):
    """:func:`lsq.least_squares_solve` capped at :data:`MAX_NFEV` evaluations a frame."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from lsq import least_squares_solve

    return least_squares_solve(*args, max_nfev=MAX_NFEV, **kwargs)


def run(name: str, tmp: Path, solver=None) -> dict:
    from fauna_usd.stage.eval_io import evaluate_shot
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import TrackOptions, track

    shot_dir = tmp / (name + ("_lsq" if solver else ""))
    shutil.copytree(ROOT / "sample_stages" / name, shot_dir)
    t0 = time.perf_counter()
    summary = track(Shot.open(shot_dir), TrackOptions(solver=solver))
    wall = time.perf_counter() - t0
    report = evaluate_shot(shot_dir, shot_dir / "truth.usda")
    return {"summary": summary, "wall": wall, "report": report}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "BENCHMARKS.md")
    p.add_argument("--only", choices=SAMPLES)
    a = p.parse_args(argv)
    import fauna_usd  # noqa: F401  (schemas)

    rows, stages = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for name in SAMPLES:
            if a.only and name != a.only:
                continue
            r = run(name, Path(tmp))
            lsq = run(name, Path(tmp), solver=least_squares_solver)
            s, rep = r["summary"], r["report"]
            n = len(s.frames)
            tr, ky = rep["track"]["overall"], rep["keys"]["overall"]
            lq = lsq["report"]["track"]["overall"]
            rows.append(f"| {name} | {n} | {tr['position_mm']:.0f} / {tr['angle_deg']:.1f} / "
                        f"{tr['pixels']:.1f} | {lq['position_mm']:.0f} / {lq['angle_deg']:.1f} / "
                        f"{lq['pixels']:.1f} | {ky['position_mm']:.0f} / {ky['angle_deg']:.1f} / "
                        f"{ky['pixels']:.1f} | {n / r['wall']:.2f} / {n / lsq['wall']:.2f} |")
            total = sum(s.timings.values()) or 1.0
            stages.append(f"| {name} | " + " | ".join(
                f"{1000 * s.timings.get(k, 0.0) / n:.1f} ({100 * s.timings.get(k, 0.0) / total:.0f}%)"
                for k in ("decode", "prepare", "propagate", "occlusion", "snap", "solve", "author"))
                + " |")
            print(rows[-1])
    text = "\n".join([
        "# Benchmarks",
        "",
        f"Written by `python benchmarks/samples_accuracy.py` on {time.strftime('%Y-%m-%d')}; "
        f"machine: {machine()}; offscreen GL through EGL (Mesa llvmpipe).",
        "",
        "## Accuracy: track (default options), the same track with a generic least-squares solve, "
        "and key-pose interpolation alone",
        "",
        "Mean over joints and frames: 3D joint position (mm) / joint angle (degrees) / 2D joint position (pixels).",
        "The least-squares track replaces only the solve (scipy.optimize.least_squares over the same",
        "residuals); snakes, prediction and occlusion are the same.",
        "",
        "| sample | frames | track (closed form) | track (least squares) | key interpolation | frames/s (closed / lsq) |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        "## Time per frame and stage (ms, share)",
        "",
        "| sample | decode | prepare | propagate | occlusion | snap | solve | author |",
        "|---|---|---|---|---|---|---|---|",
        *stages,
        "",
        "Per-frame solver comparisons on the solver's own problems: `benchmarks/solver_vs_least_squares.py`.",
        "",
    ])
    a.out.write_text(text)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
