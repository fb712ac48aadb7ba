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


def test_a_slide_along_the_snakes_is_tracked_with_the_flow_along_them(slide_shot, tmp_path):
    err = _track(slide_shot, tmp_path, "along")
    # The keys alone are off by the whole slide mid-shot (19 px); the track follows it.
    assert np.max(err) < 4.0, err.round(1)
    assert np.mean(err) < 2.0, err.round(1)


def test_across_only_carrying_misses_the_slide(slide_shot, tmp_path):
    """``fauna:flowAlong`` 0 (before 2026-12-22): along the snakes the keys' motion alone."""
    err = _track(slide_shot, tmp_path, "across", flow_along=0.0)
    assert np.max(err) > 8.0, err.round(1)
