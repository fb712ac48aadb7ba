#!/usr/bin/env python3
"""Speed of the whole tracking pipeline: frames per second and the share of each stage.

Usage::

    python benchmarks/pipeline_speed.py [SHOT]      # default: a generated figure-1 shot

Tracks the shot (into a temporary copy, so nothing of yours is touched) and
prints frames per second, milliseconds per frame for each stage (decode,
prepare, propagate, occlusion, snap, solve, author) with its share, and, as
the baseline measured in the same run, the time to decode the frames alone.
"""

from __future__ import annotations

import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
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
