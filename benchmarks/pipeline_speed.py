#!/usr/bin/env python3
"""Speed of the whole tracking pipeline: frames per second and the share of each stage.

Usage::

    python benchmarks/pipeline_speed.py [SHOT]      # default: a generated figure-1 shot

Tracks the shot (into a temporary copy, so nothing of yours is touched) and
prints frames per second, milliseconds per frame for each stage (decode,
prepare, propagate, occlusion, snap, solve, author) with its share, and, as
the baseline measured in the same run, the time to decode the frames alone.

Comparing two source trees (e.g. main's checkout and a branch)::

    python benchmarks/pipeline_speed.py --compare OTHER_TREE [--repeat 3] [--one-way]
        [--occlusion egl|analytic|none] SHOT [SHOT ...]

tracks a copy of each shot with ``OTHER_TREE``'s code and with this tree's, one after the
other, ``--repeat`` times (alternating, so both see the same machine state), each in a fresh
process (``fauna-usd track`` options: the default two-way track unless ``--one-way``). Printed
per run and as medians: wall seconds, the process's user and system CPU seconds (the backward
pass's spawned process included), the main thread's CPU milliseconds per frame per stage, the
load average, and whether the two trees' ``solve.usda`` are byte-identical.
"""

from __future__ import annotations

import argparse
import hashlib
import json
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


STAGES = ("decode", "prepare", "propagate", "occlusion", "snap", "solve", "author")


def _child(shot: Path, one_way: bool, occlusion: str) -> int:
    """Track ``shot`` in place with the ``fauna_usd`` on ``sys.path``; print one JSON line."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from resolution_speed import _cpu_timer

    import fauna_usd
    import fauna_usd.stage  # noqa: F401  (registers the schemas)
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import TrackOptions, track

    shot_ = Shot.open(shot)
    cpu, restore = _cpu_timer()
    try:
        summary = track(shot_, TrackOptions(both_ways=not one_way, occlusion=occlusion))
    finally:
        restore()
    n = len(summary.frames)
    text = (shot / "solve.usda").read_bytes()
    out = {
        "tree": str(Path(fauna_usd.__file__).resolve().parents[1]),
        "n": n,
        "track_wall": summary.wall,
        "stage_cpu_ms": {k: 1000 * cpu.get(k, 0.0) / n for k in STAGES},
        "solve_sha": hashlib.sha256(text).hexdigest(),
    }
    print("RESULT " + json.dumps(out), flush=True)
    return 0


def _run_tree(tree: Path, src: Path, dst: Path, one_way: bool, occlusion: str) -> dict:
    """Track a copy of ``src`` at ``dst`` in a fresh process with ``tree``'s code."""
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst, symlinks=True)
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(dst), "--occlusion", occlusion]
    cmd += ["--one-way"] if one_way else []
    r0, load0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), os.getloadavg()[0], time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    wall, r1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode or not lines:
        raise RuntimeError(f"{tree}: track of {src} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    res = json.loads(lines[-1][len("RESULT ") :])
    if Path(res["tree"]) != tree.resolve():
        raise RuntimeError(f"the child imported fauna_usd from {res['tree']}, not {tree}")
    res.update(
        wall=wall,
        user=r1.ru_utime - r0.ru_utime,
        sys=r1.ru_stime - r0.ru_stime,
        load=(load0 + os.getloadavg()[0]) / 2,
    )
    return res


def compare(trees, shots, repeat: int, one_way: bool, occlusion: str) -> int:
    """Track each shot with each tree, alternating, ``repeat`` times; print the figures."""
    import statistics

    names = [f"{t.name or t}" for t in trees]
    if names[0] == names[1]:
        names = [str(t) for t in trees]
    mode = "one-way" if one_way else "two-way"
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; {mode}, occlusion {occlusion}"
    )
    same_all = True
    with tempfile.TemporaryDirectory() as tmp:
        for src in shots:
            runs = {name: [] for name in names}
            for i in range(repeat):
                for name, tree in zip(names, trees) if i % 2 == 0 else reversed(list(zip(names, trees))):
                    r = _run_tree(
                        tree, src, Path(tmp) / f"{src.name}_{len(runs[name])}_{name}", one_way, occlusion
                    )
                    runs[name].append(r)
                    print(
                        f"  {src.name} {name:>12s} run {len(runs[name])}: wall {r['wall']:.2f} s, user {r['user']:.2f} s, "
                        f"sys {r['sys']:.2f} s, load {r['load']:.2f}",
                        flush=True,
                    )
            print(f"{src.name} ({runs[names[0]][0]['n']} frames), medians of {repeat}:")
            print(
                f"  {'tree':>12s} {'wall s':>7s} {'user s':>7s} {'sys s':>6s} "
                + " ".join(f"{k:>9s}" for k in STAGES)
            )
            for name in names:
                rs = runs[name]
                med = {k: statistics.median(r[k] for r in rs) for k in ("wall", "user", "sys")}
                st = {k: statistics.median(r["stage_cpu_ms"][k] for r in rs) for k in STAGES}
                print(
                    f"  {name:>12s} {med['wall']:7.2f} {med['user']:7.2f} {med['sys']:6.2f} "
                    + " ".join(f"{st[k]:9.2f}" for k in STAGES)
                )
            shas = {r["solve_sha"] for name in names for r in runs[name]}
            same_all &= len(shas) == 1
            print(
                f"  (stages: main-thread CPU ms/frame) solve.usda identical across trees and runs: {len(shas) == 1}"
            )
    return 0 if same_all else 1


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ("--compare", "--child"):
        p = argparse.ArgumentParser(description="Compare two source trees' tracking speed")
        p.add_argument("--compare", type=Path, help="the other source tree (e.g. main's checkout)")
        p.add_argument("--child", type=Path, help=argparse.SUPPRESS)
        p.add_argument("--repeat", type=int, default=3)
        p.add_argument("--one-way", action="store_true")
        p.add_argument("--occlusion", default="egl")
        p.add_argument("shots", nargs="*", type=Path)
        a = p.parse_args(argv)
        if a.child:
            return _child(a.child, a.one_way, a.occlusion)
        shots = [s.parent if s.suffix == ".usda" else s for s in a.shots] or [
            ROOT / "sample_stages" / "dancer"
        ]
        return compare([a.compare.resolve(), ROOT], shots, a.repeat, a.one_way, a.occlusion)
    import fauna_usd.stage  # noqa: F401  (registers the schemas)
    from fauna_usd.images import read_image
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import track

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if argv:
            src = Path(argv[0])
            src = src.parent if src.suffix == ".usda" else src
            shutil.copytree(src, tmp / "shot", symlinks=True)
        else:
            sys.path.insert(0, str(ROOT / "tests"))
            import figure_shot

            shutil.move(str(figure_shot.build(tmp / "gen", n=48)), tmp / "shot")
        shot = Shot.open(tmp / "shot")
        frames = list(shot.frames)
        paths = [shot.frame_path(f) for f in frames]
        t0 = time.perf_counter()
        for p in paths:
            read_image(p)
        decode = (time.perf_counter() - t0) / len(frames)
        summary = track(shot)
        n = len(summary.frames)
        total = sum(summary.timings.values())
        print(
            f"machine: {platform.processor() or platform.machine()}, {platform.python_implementation()} "
            f"{platform.python_version()}; shot {shot.plane.width}x{shot.plane.height}, {n} frames, "
            f"{len(shot.snake_prims())} snakes, {len(shot.model.hierarchy)} segments, "
            f"occlusion {summary.occlusion_method}"
        )
        print(f"pipeline: {summary.fps:.1f} frames/s ({1000 * summary.wall / n:.1f} ms/frame)")
        for k, v in summary.timings.items():
            print(f"  {k:10s} {1000 * v / n:7.2f} ms/frame  {100 * v / total:5.1f} %")
        print(
            f"baseline, decode alone: {1000 * decode:.2f} ms/frame "
            f"(pipeline / decode = {summary.wall / n / decode:.1f}x)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
