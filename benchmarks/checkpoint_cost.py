"""Checkpoint cost: the journal (one chunk of new frames a save) against the old whole-layer save.

A synthetic :class:`fauna_usd.results.FrameResult` stream (the pose of every
segment, every snake's points, visibility, residuals and anchors, random
values of the right shapes) goes through :class:`fauna_usd.stage.solve_io.SolveWriter`
on a copy of ``sample_stages/quadruped`` (its model and 8 snakes; 16 points a
snake: about 18 KB a frame in solve.usda, near the 16 KB of the 2,400-frame track of issue 13 whose 38 MB
result is quoted there), with a checkpoint every 10 frames as ``track`` makes by default. No
tracking, so 10,000 frames are affordable. Measured in one run, so the ratios
hold on a loaded machine:

* time per save at 100, 1,000 and 10,000 frames: the journal's chunk
  (``SolveWriter.checkpoint`` once its journal is open) and, on the same
  in-memory layer, the old save (``Sdf.Layer.Export`` of the whole layer to a
  temporary file and a rename, the code before the journal);
* bytes written by all checkpoints of a 2,400-frame track, both ways (the old
  path's whole saves measured at every 12th checkpoint, linear between);
* peak memory against shot length: the resident high-water mark (VmHWM, reset
  once the shot is open) of a fresh process writing N frames.

Usage::

    PYTHONPATH=. python benchmarks/checkpoint_cost.py [--points 16] [--every 10]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_stages" / "quadruped"


def frame_result(rng, n_segments: int, snakes: list, points: int):
    from fauna_usd.results import FrameResult, SnakeResult, WorldMotion

    q = rng.normal(size=(n_segments, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return FrameResult(
        snakes={
            s: SnakeResult(rng.uniform(0, 300, (points, 2)), rng.random(points) > 0.2, rng.random(points))
            for s in snakes
        },
        rotations=q,
        root_translate=rng.normal(size=3),
        world=WorldMotion(rng.normal(size=2), float(rng.normal())),
        anchors_world={s: rng.normal(size=(points, 3)) for s in snakes},
        mean_residual=float(rng.random()),
    )


def open_copy(tmp: Path):
    import fauna_usd.stage  # noqa: F401  (schemas first)
    from fauna_usd.stage.shot import Shot
    from fauna_usd.stage.solve_io import SolveWriter

    shutil.copytree(SAMPLE, tmp / "shot")
    shot = Shot.open(tmp / "shot")
    names = [p.GetName() for p in shot.snake_prims()]
    writer = SolveWriter(shot, names)
    writer.clear()
    writer.make_specs()
    return shot, writer, names


def old_save(layer) -> int:
    """The save before the journal: the whole layer exported to a temporary file, renamed."""
    path = Path(layer.realPath)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.usda")
    layer.Export(str(tmp))
    os.replace(tmp, path)
    return path.stat().st_size


def journal_bytes(shot) -> int:
    from fauna_usd.stage.solve_io import journal_dir

    d = journal_dir(shot)
    return sum(p.stat().st_size for p in d.iterdir()) if d.is_dir() else 0


def stream(writer, names, n: int, every: int, points: int, *, seed=0, on_save=None, last_full: bool = True):
    """Write frames 1..n with a checkpoint every ``every`` frames; ``on_save(frame, seconds)``."""
    rng = np.random.default_rng(seed)
    nseg = len(writer.segment_paths)
    for f in range(1, n + 1):
        writer.write_frame(f, frame_result(rng, nseg, names, points))
        if f % every == 0 or f == n:
            if f == n and not last_full:
                return
            t0 = time.perf_counter()
            writer.checkpoint(first=1, last=n, done=f, options={})
            if on_save:
                on_save(f, time.perf_counter() - t0)


def per_save(n: int, every: int, points: int) -> dict:
    """Seconds per save at frame ``n``: the last chunks before it, and the old save there."""
    with tempfile.TemporaryDirectory() as d:
        shot, writer, names = open_copy(Path(d))
        times = []
        stream(writer, names, n, every, points, on_save=lambda f, s: times.append((f, s)), last_full=False)
        new = [s for f, s in times if f > every][-5:]  # the first save opens the journal
        chunk = max(p.stat().st_size for p in sorted((shot.dir / ".solve.journal").iterdir())[-3:])
        old = []
        for _ in range(3):
            t0 = time.perf_counter()
            size = old_save(writer.layer)
            old.append(time.perf_counter() - t0)
        return {
            "frames": n,
            "new_s": float(np.median(new)),
            "old_s": float(np.median(old)),
            "chunk_bytes": chunk,
            "layer_bytes": size,
        }


def bytes_written(n: int, every: int, points: int, sample: int = 12) -> dict:
    """Bytes all checkpoints of an ``n``-frame track write, journal and old save."""
    with tempfile.TemporaryDirectory() as d:
        shot, writer, names = open_copy(Path(d))
        written = [0]
        solve = Path(writer.layer.realPath)

        def count(f, s):
            if f == every or f == n:  # whole saves of solve.usda
                written[0] += solve.stat().st_size
            else:
                written[0] += (
                    sorted((shot.dir / ".solve.journal").iterdir(), key=lambda p: p.stat().st_mtime_ns)[-1]
                    .stat()
                    .st_size
                )

        t0 = time.perf_counter()
        stream(writer, names, n, every, points, on_save=count)
        new_s = time.perf_counter() - t0
        final = solve.stat().st_size
    with tempfile.TemporaryDirectory() as d:
        # The old path, measured at every ``sample``-th checkpoint (a whole save takes seconds
        # at thousands of frames) and summed linearly in between: a text layer's size and
        # save time grow linearly with the frames it holds.
        shot, writer, names = open_copy(Path(d))
        rng = np.random.default_rng(0)
        marks, sizes, secs = [], [], []
        t0 = time.perf_counter()
        saves = [f for f in range(1, n + 1) if f % every == 0 or f == n]
        for f in range(1, n + 1):
            writer.write_frame(f, frame_result(rng, len(writer.segment_paths), names, points))
            k = saves.index(f) if f in saves else -1
            if k >= 0 and (k % sample == 0 or f == n):
                t1 = time.perf_counter()
                sizes.append(old_save(writer.layer))
                secs.append(time.perf_counter() - t1)
                marks.append(f)
        old = float(np.interp(saves, marks, sizes).sum())
        old_save_s = float(np.interp(saves, marks, secs).sum())
        old_s = time.perf_counter() - t0 - sum(secs) + old_save_s
    return {
        "frames": n,
        "new_bytes": written[0],
        "old_bytes": old,
        "result_bytes": final,
        "new_run_s": new_s,
        "old_run_s": old_s,
        "old_save_s": old_save_s,
        "old_measured": len(marks),
        "saves": len(saves),
    }


def _status_mb(key: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024
    return float("nan")


def peak_memory_child(n: int, every: int, points: int, mode: str) -> None:
    """Resident memory once the shot is open, and the peak while ``n`` frames are written and
    checkpointed (the kernel's high-water mark VmHWM, reset first through clear_refs)."""
    with tempfile.TemporaryDirectory() as d:
        shot, writer, names = open_copy(Path(d))
        try:
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")  # resets VmHWM to the present resident size
        except OSError:
            pass
        base = _status_mb("VmRSS")
        if mode == "new":
            stream(writer, names, n, every, points)
        else:  # the old path's peak: the whole layer in memory and one whole save
            rng = np.random.default_rng(0)
            for f in range(1, n + 1):
                writer.write_frame(f, frame_result(rng, len(writer.segment_paths), names, points))
            old_save(writer.layer)
        peak = _status_mb("VmHWM")
    print(
        json.dumps(
            {
                "base_mb": base,
                "peak_mb": peak,
                "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            }
        )
    )


def peak_memory(n: int, every: int, points: int, mode: str) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", mode, str(n), "--every", str(every), "--points", str(points)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def saves(a) -> None:
    print("\ntime per save at frame N (median; journal: the last 5 chunks, old: 3 whole saves)")
    print(
        f"{'frames':>7} {'journal ms':>11} {'old ms':>9} {'old/journal':>12} {'chunk KB':>9} {'layer MB':>9}"
    )
    for n in (100, 1000, 10000):
        r = per_save(n, a.every, a.points)
        print(
            f"{n:>7} {1e3 * r['new_s']:>11.2f} {1e3 * r['old_s']:>9.1f} "
            f"{r['old_s'] / r['new_s']:>12.0f} {r['chunk_bytes'] / 1e3:>9.1f} "
            f"{r['layer_bytes'] / 1e6:>9.1f}"
        )


def written(a) -> None:
    b = bytes_written(2400, a.every, a.points)
    print(
        f"\nbytes written by the checkpoints of a {b['frames']}-frame track "
        f"(result {b['result_bytes'] / 1e6:.1f} MB):"
    )
    print(f"  journal {b['new_bytes'] / 1e6:8.1f} MB   (run {b['new_run_s']:.1f} s)")
    print(
        f"  old     {b['old_bytes'] / 1e6:8.1f} MB   (run {b['old_run_s']:.1f} s, of which saving "
        f"{b['old_save_s']:.1f} s; {b['old_measured']} of its {b['saves']} saves measured, "
        "linear between)"
    )


def memory(a) -> None:
    print("\nresident memory of a fresh process once the shot is open -> peak while writing, MB")
    for n in (100, 1000, 10000):
        new, old = (peak_memory(n, a.every, a.points, m) for m in ("new", "old"))
        print(
            f"  {n:>6} frames: journal {new['base_mb']:.0f} -> {new['peak_mb']:.0f}   "
            f"old {old['base_mb']:.0f} -> {old['peak_mb']:.0f}"
        )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", type=int, default=16, help="points a snake (default 16)")
    p.add_argument("--every", type=int, default=10, help="frames a checkpoint (default 10)")
    p.add_argument("--only", choices=("saves", "bytes", "memory"), help="one part of the figures")
    p.add_argument("--child", nargs=2, metavar=("MODE", "N"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        peak_memory_child(int(a.child[1]), a.every, a.points, a.child[0])
        return 0
    print(f"quadruped model and snakes, {a.points} points a snake, a checkpoint every {a.every} frames")
    if a.only in (None, "saves"):
        saves(a)
    if a.only in (None, "bytes"):
        written(a)
    if a.only in (None, "memory"):
        memory(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
