"""Shared test fixtures: paths, generated plates, the CLI as a subprocess."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import fauna_usd.stage  # noqa: E402,F401  (registers the schemas before any stage opens)

REPO = Path(__file__).resolve().parents[1]
#: The bundled quadruped sample (32 frames, keys at 1 and 17, user points every 8 frames).
QUADRUPED = REPO / "sample_stages" / "quadruped"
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


def copy_shot(src: Path, dst: Path, *, ignore: tuple = ()) -> Path:
    """A copy of the shot folder ``src`` (layers, plates and all) at ``dst``; returns ``dst``.

    Shared shots (the session fixtures below, the samples) are read-only: a test that changes
    a shot changes its own copy."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(*ignore) if ignore else None)
    return dst


def cut_sample(dst: Path, n: int, src: Path = QUADRUPED) -> Path:
    """A copy of a sample shot (the quadruped) at ``dst`` with only frames 1..n: its layers'
    time samples after ``n`` and its plates after ``n`` removed, its end time ``n``; without
    its truth.usda. Returns ``dst``."""
    from pxr import Sdf

    copy_shot(src, dst, ignore=("truth.usda",))
    for name in ("shot.usda", "setup.usda"):
        layer = Sdf.Layer.FindOrOpen(str(dst / name))
        layer.endTimeCode = n
        specs = []

        def visit(spec, out=specs):
            out.extend(spec.attributes)
            for c in spec.nameChildren:
                visit(c)

        for root in layer.rootPrims:
            visit(root)
        for a in specs:
            for t in layer.ListTimeSamplesForPath(a.path):
                if t > n:
                    layer.EraseTimeSample(a.path, t)
        layer.Save()
    for f in (dst / "plates").glob("f.*.png"):
        if int(f.name.split(".")[1]) > n:
            f.unlink()
    return dst


#: Frames of the shared figure shot (tests/figure_shot.py) of the tracker's end-to-end tests.
FIGURE_FRAMES = 24
#: The tracker settings of the figure shot: its snakes wrap the free ends of the segments and
#: the motion is smooth, so across-edge fitting and constant-velocity prediction (both
#: documented options of the tracker).
#: The figure shot measures the closed-form passes (the paper's solve): the joint refinement
#: (``solve_refine``, the default since 2026-12-18) is worse on this clean three-segment shot
#: (2-4 degrees mean against under 1; README, "What has been measured"), and one pass of it
#: (``both_ways`` False; the two-way track, the default since 2026-12-22, is measured apart).
FIGURE_OPTIONS = dict(across_edges=True, velocity=1.0, solve_refine=0, both_ways=False)
#: The figure shot's snakes carry across them only (``fauna:flowAlong`` 0, the carry before
#: 2026-12-22): its motion is a smooth sine that the constant-velocity prediction extrapolates
#: almost exactly, better than the flow along its wrapped tips (the default there is measured
#: in tests/test_carry_along.py).
FIGURE_FLOW_ALONG = 0.0


@pytest.fixture(scope="session")
def figure24(tmp_path_factory) -> Path:
    """The 24-frame figure shot, rendered and set up once a session: a folder holding
    ``shot/`` (untracked) and ``truth.npz``. Read-only: tests copy it (:func:`copy_shot`)."""
    import figure_shot

    folder = tmp_path_factory.mktemp("figure24")
    figure_shot.build(folder, n=FIGURE_FRAMES, flow_along=FIGURE_FLOW_ALONG)
    return folder


@pytest.fixture(scope="session")
def figure24_tracked(figure24, tmp_path_factory):
    """:func:`figure24`'s shot tracked once, uninterrupted, with :data:`FIGURE_OPTIONS` (in
    process, the default occlusion): ``(shot_dir, summary)``. Read-only for the tests."""
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import TrackOptions, track

    shot_dir = copy_shot(figure24 / "shot", tmp_path_factory.mktemp("figure24_tracked") / "shot")
    summary = track(Shot.open(shot_dir), TrackOptions(**FIGURE_OPTIONS))
    return shot_dir, summary
