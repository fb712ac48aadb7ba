#!/usr/bin/env python3
"""Tracking speed at studio resolutions, with the window and prefetch against the whole plate.

Usage::

    python benchmarks/resolution_speed.py --work /tmp/res [--sizes 640x480,1920x1080,3840x2160]
        [--frames 40] [--samples dancer,playground] [--write]

For each size a synthetic human shot is made once by ``fauna-usd synth`` (CMU 01_01, every 4th
motion frame, a key every 30 frames, automatic snakes) and cached in ``--work``; a copy is
tracked with the default options (the window of :mod:`fauna_usd.window` and the read-ahead of
:mod:`fauna_usd.prefetch`) and another with both off (``window=False, prefetch=False``: the whole
plate, as before them), one after the other in the same run. Printed per size and path: frames
per second (wall), milliseconds per frame per stage (decode, prepare, propagate, occlusion, snap,
solve, author; wall / main-thread CPU), the process's CPU milliseconds per frame and the main thread's (on a
machine with a free core for the reader thread the frame rate is about 1000 / main-thread CPU
ms), the snap window's mean share of the plate, the load average, the mean per-joint position
error against the shot's truth.usda (mm, ``fauna-usd eval``), and the ratio of the two paths;
then the largest difference between the two paths' solve.usda values (points in pixels, joint
rotations in degrees, root translation in world units). ``--samples`` does the same on
sample_stages shots. ``--write`` puts the tables into benchmarks/BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MOTION = ROOT.parent / "shared" / "data" / "mocap" / "cmu" / "01_01.bvh"
STAGES = ("decode", "prepare", "propagate", "occlusion", "snap", "solve", "author")
MARK = "resolution_speed"


def synth(work: Path, size: str, frames: int, motion: Path) -> Path:
    """The cached synthetic shot of ``size`` (made once)."""
    out = work / f"human_{size}_{frames}"
    if (out / "shot.usda").is_file():
        return out
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "fauna_usd", "synth", "--motion", str(motion), "--out", str(out)]
    cmd += ["--count", str(frames), "--step", "4", "--size", size, "--keys-every", "30", "--force"]
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return out


def _cpu_timer():
    """Patch the track's stage timer so it also sums the main thread's CPU seconds per stage."""
    import fauna_usd.track_state as ts

    cpu: dict = {}
    base = ts.Timer.__call__

    def call(self, name):
        ctx = base(self, name)

        class _Both:
            def __enter__(self_):
                self_.c0 = time.thread_time()
                return ctx.__enter__()

            def __exit__(self_, *exc):
                cpu[name] = cpu.get(name, 0.0) + time.thread_time() - self_.c0
                return ctx.__exit__(*exc)

        return _Both()

    ts.Timer.__call__ = call
    return cpu, lambda: setattr(ts.Timer, "__call__", base)


def run(src: Path, dst: Path, *, window: bool, frames: range | None = None) -> dict:
    """Track a copy of ``src`` in ``dst``; timings and the window's share."""
    import fauna_usd.stage  # noqa: F401
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import TrackOptions, track
    from fauna_usd.track_state import TrackState

    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst, symlinks=True)
    shot = Shot.open(dst)
    areas = []
    close = TrackState.close

    def keep_area(self):
        areas.extend(self.window.area)
        close(self)

    TrackState.close = keep_area
    cpu, restore = _cpu_timer()
    load0 = os.getloadavg()[0]
    c0, t0 = time.process_time(), time.thread_time()
    try:
        summary = track(shot, TrackOptions(window=window, prefetch=window, frames=frames))
    finally:
        restore()
        TrackState.close = close
    cpu_all, main_all = time.process_time() - c0, time.thread_time() - t0
    load = (load0 + os.getloadavg()[0]) / 2
    n = len(summary.frames)
    mm = float("nan")
    if (dst / "truth.usda").is_file() and frames is None:
        from fauna_usd.stage.eval_io import evaluate_shot

        mm = evaluate_shot(dst, dst / "truth.usda")["track"]["overall"]["position_mm"]
    return {
        "mm": mm,
        "n": n,
        "fps": summary.fps,
        "wall": {k: 1000 * summary.timings.get(k, 0.0) / n for k in STAGES},
        "cpu_stage": {k: 1000 * cpu.get(k, 0.0) / n for k in STAGES},
        "cpu": 1000 * cpu_all / n,
        "main": 1000 * main_all / n,
        "area": float(np.mean(areas)) if areas else 1.0,
        "load": load,
        "size": f"{shot.plane.width}x{shot.plane.height}",
        "snakes": len(shot.snake_prims()),
    }


def solve_difference(a: Path, b: Path) -> dict:
    """Largest differences between two solve.usda layers' time samples: ``points`` (px),
    ``rotation`` (degrees), ``translate`` (world units), ``other`` (any other value)."""
    from pxr import Gf, Sdf

    la, lb = Sdf.Layer.FindOrOpen(str(a / "solve.usda")), Sdf.Layer.FindOrOpen(str(b / "solve.usda"))
    out = {"points": 0.0, "rotation": 0.0, "translate": 0.0, "other": 0.0, "missing": 0}

    def walk(spec):
        for attr in spec.attributes:
            for t in la.ListTimeSamplesForPath(attr.path):
                va = la.QueryTimeSample(attr.path, t)
                vb = lb.QueryTimeSample(attr.path, t) if lb.GetAttributeAtPath(attr.path) else None
                if vb is None:
                    out["missing"] += 1
                    continue
                if va == vb:
                    continue
                if isinstance(va, Gf.Quatf):
                    qa = np.array([va.GetReal(), *va.GetImaginary()])
                    qb = np.array([vb.GetReal(), *vb.GetImaginary()])
                    c = min(1.0, abs(float(np.dot(qa, qb))) / (np.linalg.norm(qa) * np.linalg.norm(qb)))
                    out["rotation"] = max(out["rotation"], float(np.degrees(2 * np.arccos(c))))
                    continue
                try:
                    d = np.abs(np.asarray(va, float) - np.asarray(vb, float))
                except (TypeError, ValueError):
                    out["other"] = max(out["other"], float(va != vb))
                    continue
                d = float(np.nanmax(d)) if d.size else 0.0
                name = attr.name
                key = "points" if "oints" in name else "translate" if "translate" in name else "other"
                if key == "other" and ("esidual" in name or "onfidence" in name):
                    key = name.split(":")[-1]
                out[key] = max(out.get(key, 0.0), d)
        for child in spec.nameChildren:
            walk(child)

    walk(la.pseudoRoot)
    return out


def table(rows) -> list:
    head = "| shot | path | fps | " + " | ".join(STAGES) + " | CPU ms | main CPU ms | window | load | mm |"
    lines = [head, "|" + "---|" * (len(STAGES) + 8)]
    for name, path, r in rows:
        lines.append(
            f"| {name} ({r['size']}, {r['snakes']} snakes) | {path} | {r['fps']:.2f} | "
            + " | ".join(f"{r['wall'][k]:.1f} / {r['cpu_stage'][k]:.1f}" for k in STAGES)
            + f" | {r['cpu']:.0f} | {r['main']:.0f} | {100 * r['area']:.0f}% | {r['load']:.1f} | {r['mm']:.1f} |"
        )
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--work", type=Path, required=True, help="folder for the cached shots and the runs")
    p.add_argument("--sizes", default="640x480,1920x1080,3840x2160")
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--samples", default="", help="sample_stages shots to compare too, e.g. dancer")
    p.add_argument("--motion", type=Path, default=MOTION)
    p.add_argument("--write", action="store_true", help="write the tables into BENCHMARKS.md")
    a = p.parse_args(argv)
    a.work.mkdir(parents=True, exist_ok=True)
    shots = [(s, synth(a.work, s, a.frames, a.motion)) for s in a.sizes.split(",") if s]
    shots += [(s, ROOT / "sample_stages" / s) for s in a.samples.split(",") if s]
    rows, diffs = [], []
    # Warm-up: the process's first track pays the imports and the GL set-up.
    warm = run(shots[0][1], a.work / "run_warmup", window=True, frames=range(1, 3))
    print(f"warm-up: {warm['n']} frames", flush=True)
    for name, src in shots:
        res = {}
        for path, window in (("window", True), ("whole plate", False)):
            res[path] = run(src, a.work / f"run_{name}_{'w' if window else 'f'}", window=window)
            rows.append((name, path, res[path]))
        d = solve_difference(a.work / f"run_{name}_w", a.work / f"run_{name}_f")
        ratio = res["window"]["fps"] / max(res["whole plate"]["fps"], 1e-9)
        cpu_ratio = res["whole plate"]["main"] / max(res["window"]["main"], 1e-9)
        diffs.append(
            f"| {name} | {ratio:.2f}x | {cpu_ratio:.2f}x | {1000 / res['window']['main']:.1f} | "
            f"{d['points']:.3g} | {d['rotation']:.3g} | {d['translate']:.3g} | {d.get('other', 0):.3g} |"
        )
        print("\n".join(table(rows[-2:])), flush=True)
        print(diffs[-1], flush=True)
    lines = table(rows) + [
        "",
        "| shot | fps ratio (window / whole, wall) | main-thread CPU ratio (whole / window) | "
        "1000 / main-thread CPU ms | max point diff px | max rotation diff deg | "
        "max root translate diff | other |",
        "|---|---|---|---|---|---|---|---|",
        *diffs,
    ]
    print("\n".join(lines))
    if a.write:
        md = ROOT / "benchmarks" / "BENCHMARKS.md"
        text = md.read_text()
        block = (
            f"<!-- {MARK} -->\n## Studio resolutions: the window and prefetch against the whole plate\n\n"
            f"Written by `python benchmarks/resolution_speed.py` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
            f" ({a.frames}-frame synthetic human shots of CMU 01_01, automatic snakes, default track; "
            "per stage: milliseconds per frame, wall / the main thread's CPU; CPU ms: the process's and "
            "the main thread's CPU ms per frame; "
            "window: the snap window's mean share of the plate; load: the 1-minute load average "
            "of this shared 2-core machine during the run; mm: mean per-joint position error against truth).\n\n"
            + "\n".join(lines)
            + f"\n<!-- /{MARK} -->\n"
        )
        if f"<!-- {MARK} -->" in text:
            pre, rest = text.split(f"<!-- {MARK} -->", 1)
            text = pre + block + rest.split(f"<!-- /{MARK} -->\n", 1)[1]
        else:
            text = text.rstrip("\n") + "\n\n" + block
        md.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
