"""Time fauna_usd's BVH reader against bvhio on CMU 01_01.bvh (2752 frames, 31 joints).

Prints seconds per step and ratios against bvhio measured in the same run:
parsing to channel data (bvhio.readAsBvh vs fauna_usd.mocap.read_bvh), and
world joint positions of every frame (bvhio.readAsHierarchy + loadPose per
frame vs read_bvh + joint_positions). Run: ``python benchmarks/bench_mocap_read.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import bvhio

from fauna_usd.mocap import joint_positions, read_bvh


def _best(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> int:
    repo = Path(__file__).resolve().parents[1]
    path = next(
        (
            up / "shared/data/mocap/cmu/01_01.bvh"
            for up in repo.parents
            if (up / "shared/data/mocap/cmu/01_01.bvh").is_file()
        ),
        None,
    )
    if path is None:
        print("01_01.bvh not found beside the repository")
        return 1
    ours_parse = _best(lambda: read_bvh(path), 5)
    theirs_parse = _best(lambda: bvhio.readAsBvh(str(path)), 2)
    ours_fk = _best(lambda: joint_positions(read_bvh(path)), 3)

    def bvhio_all():
        root = bvhio.readAsHierarchy(str(path))
        joints = [j for j, _, _ in root.layout()]
        for f in range(len(root.Keyframes)):
            root.loadPose(f, recursive=True)
            [j.PositionWorld for j in joints]

    theirs_fk = _best(bvhio_all, 1)
    print(
        f"parse      : fauna_usd {ours_parse:.3f} s, bvhio.readAsBvh {theirs_parse:.3f} s, "
        f"ratio {theirs_parse / ours_parse:.1f}x"
    )
    print(
        f"all frames : fauna_usd {ours_fk:.3f} s, bvhio hierarchy + loadPose {theirs_fk:.3f} s, "
        f"ratio {theirs_fk / ours_fk:.1f}x"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
