"""The dense flow's motion along a snake (``fauna:flowAlong``) on a generated shot.

The figure's chain slides along its own axis and back while its keys (first and last frame,
both at rest) say it stays put; its snakes run along the root segment's two long sides, so the
slide is motion along every snake. Across-only carrying leaves the points where the keys'
motion puts them and the solve cannot see the slide; the flow's motion along the snakes
follows it. Real renders, real ingest, the real tracker.
"""

import figure_shot
import numpy as np
import pytest
from conftest import copy_shot
from pxr import Sdf

from fauna_usd import rotations as rot
from fauna_usd.stage.model_io import read_poses
from fauna_usd.stage.shot import Shot
from fauna_usd.track import TrackOptions, track

N = 16
#: Peak of the slide along the chain's axis (world X), world units (19 px at 0.00625 units/px).
SLIDE = 0.12


def _slide(n: int):
    t = np.linspace(0.0, 1.0, n)
    trans = np.stack([SLIDE * np.sin(np.pi * t), np.zeros(n), np.zeros(n)], axis=1)
    angles = np.zeros((n, 3))
    z = np.tile([0.0, 0.0, 1.0], (n, 3, 1))
    return trans, rot.from_axis_angle(z, np.radians(angles)), angles


#: The root segment's two long sides only (outline angles 90 and -90 are the sides' middles).
SIDES = [
    ("a_top", 0, np.linspace(125.0, 55.0, 6)),
    ("a_bottom", 0, np.linspace(-125.0, -55.0, 6)),
]


@pytest.fixture(scope="module")
def slide_shot(tmp_path_factory):
    folder = tmp_path_factory.mktemp("slide")
    return figure_shot.build(folder, n=N, motion=_slide, snakes=SIDES), folder


def _root_x_error_px(shot_dir, folder) -> np.ndarray:
    shot = Shot.open(shot_dir)
    root_x, _ = read_poses(shot.stage, shot.segment_paths, list(shot.frames))
    true = np.load(folder / "truth.npz")["trans"][:, 0] + shot.model.hierarchy.rest_offsets[0, 0]
    return np.abs(root_x[:, 0] - true) / figure_shot.UPP


def _track(slide_shot, tmp_path, name, flow_along=None):
    shot_dir = copy_shot(slide_shot[0], tmp_path / name)
    if flow_along is not None:
        layer = Sdf.Layer.FindOrOpen(str(shot_dir / "setup.usda"))
        for sname, _, _ in SIDES:
            spec = layer.GetPrimAtPath(f"/Shot/Snakes/{sname}")
            attr = Sdf.AttributeSpec(
                spec, "fauna:flowAlong", Sdf.ValueTypeNames.Float, Sdf.VariabilityUniform
            )
            attr.default = float(flow_along)
        layer.Save()
    track(Shot.open(shot_dir), TrackOptions(both_ways=False))
    return _root_x_error_px(shot_dir, slide_shot[1])


def test_a_slide_along_the_snakes_is_followed_by_the_flow_along_them(slide_shot, tmp_path):
    """The default carry against the across-only one (``fauna:flowAlong`` 0, before 2026-12-22).

    The keys alone miss the whole slide mid-shot (19 px); across-only carrying leaves the points
    where the keys' motion puts them. Along the root's straight sides the image fixes little
    motion along them (``DenseFlow.along_share``), so the flow there counts for part of it
    (2026-12-22: at most 10.3 px off against 17.3)."""
    along = _track(slide_shot, tmp_path, "along")
    across = _track(slide_shot, tmp_path, "across", flow_along=0.0)
    assert np.max(across) > 12.0, across.round(1)
    assert np.max(along) < 0.75 * np.max(across), (along.round(1), across.round(1))
    assert np.mean(along) < 0.75 * np.mean(across), (along.round(1), across.round(1))


def test_the_figure_shot_with_the_flow_along_its_snakes(tmp_path):
    """The figure shot (tests/figure_shot.py) with the default ``fauna:flowAlong`` 1, tracked with
    its own options: its smooth sine motion is what the constant-velocity prediction extrapolates
    almost exactly, so there the flow along the wrapped tip is the worse estimate (2026-12-22:
    mean 0.3 / 0.6 / 1.7 deg, the tip at most 4.5, against 0.6 / 0.8 / 0.8 and 2.0 across only);
    the figure's other tests carry across only (conftest.FIGURE_FLOW_ALONG)."""
    from conftest import FIGURE_OPTIONS
    from test_track_e2e import in_plane_angles

    folder = tmp_path / "figure"
    shot_dir = figure_shot.build(folder, n=24)
    track(Shot.open(shot_dir), TrackOptions(**FIGURE_OPTIONS))
    shot = Shot.open(shot_dir)
    _, rots = read_poses(shot.stage, shot.segment_paths, list(shot.frames))
    err = np.abs(in_plane_angles(rots) - np.load(folder / "truth.npz")["angles"])
    assert err.mean() < 1.0 and err.max() < 6.0, (err.mean(axis=0), err.max(axis=0))
