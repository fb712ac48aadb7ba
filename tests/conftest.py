"""Shared test fixtures: paths, generated plates, the CLI as a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import fauna_usd.stage  # noqa: E402,F401  (registers the schemas before any stage opens)

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_data(*parts: str) -> Path:
    """Path under ../shared/data, skipping the test when it is absent."""
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"{p} is not available (../shared/data sits beside the repository in CI)")
    return p


def run_cli(*args: str, cwd: Path | None = None, check: bool | None = None) -> subprocess.CompletedProcess:
    """Run ``fauna-usd ARGS`` as a user would, in a subprocess."""
    proc = subprocess.run(
        [sys.executable, "-m", "fauna_usd", *map(str, args)], capture_output=True, text=True, cwd=cwd
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"fauna-usd {' '.join(map(str, args))} failed:\n{proc.stdout}\n{proc.stderr}")
    return proc


def write_plates(folder: Path, count: int, size=(64, 48), seed=0, pattern="f.{:04d}.png", first=1) -> list:
    """Write ``count`` noisy frames with a moving bright disc; return their paths."""
    from fauna_usd.images import write_image

    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    out = []
    for k in range(count):
        img = 0.2 + 0.1 * rng.random((h, w, 3))
        disc = (xx - (w * 0.3 + k)) ** 2 + (yy - h / 2) ** 2 < (h / 4) ** 2
        img[disc] = (0.9, 0.6, 0.3)
        p = folder / pattern.format(first + k)
        write_image(p, img.astype(np.float32))
        out.append(p)
    return out


@pytest.fixture
def plates12(tmp_path) -> Path:
    """A generated 12-frame PNG sequence ``plates/f.0001.png`` ..."""
    write_plates(tmp_path / "plates", 12)
    return tmp_path / "plates"
