"""Shared helpers of the mocap tests: where the real data lives, an independent BVH reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


def _find_data() -> Path:
    """``shared/data/mocap`` beside the repository (or beside a parent, for worktrees)."""
    repo = Path(__file__).resolve().parents[1]
    for up in repo.parents:
        if (up / "shared" / "data").is_dir():
            return up / "shared" / "data" / "mocap"
    return repo.parent / "shared" / "data" / "mocap"


DATA = _find_data()


def data_file(rel: str) -> Path:
    """Path of ``shared/data/mocap/<rel>``; skips the test when the data is absent."""
    p = DATA / rel
    if not p.is_file():
        pytest.skip(f"real mocap data not found at {p} (shared/data is beside the repository)")
    return p


def bvhio_world_positions(path: Path, frames) -> tuple[list, np.ndarray]:
    """Joint names and world joint positions ``(F, J, 3)`` by bvhio (float32, MIT)."""
    bvhio = pytest.importorskip("bvhio")
    root = bvhio.readAsHierarchy(str(path))
    joints = [j for j, _, _ in root.layout()]
    out = []
    for f in frames:
        root.loadPose(int(f), recursive=True)
        out.append([list(j.PositionWorld) for j in joints])
    return [j.Name for j in joints], np.array(out, dtype=float)
