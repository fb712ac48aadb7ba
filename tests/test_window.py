"""The track's windows (fauna_usd/window.py) and the plate read-ahead (fauna_usd/prefetch.py)."""

from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest

from fauna_usd.contours.params import SnakeParams
from fauna_usd.errors import PlateError
from fauna_usd.prefetch import Prefetch
from fauna_usd.prep import PrepSettings, prepare
from fauna_usd.window import FrameWindow, flow_margin, plate_grey, prep_apron, snap_margin


def _plate(h=240, w=320, seed=0, bright_corner=False):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.random((h, w, 3)).astype(np.float32), (0, 0), 3) * 0.5 + 0.25
    cv2.circle(img, (160, 120), 40, (0.9, 0.3, 0.2), -1)
    if bright_corner:  # the plate's strongest edge, far from the snakes
        img[:20, :20] = 1.0
        img[20:40, :20] = 0.0
    return np.clip(img, 0, 1)


def _snake():
    t = np.linspace(0, np.pi, 12)
    return np.stack([160 + 40 * np.cos(t), 120 + 40 * np.sin(t)], axis=1)


@pytest.mark.parametrize(
    "settings",
    [
        PrepSettings(),
        PrepSettings(color="value", median=5, blur_sigma=1.5, levels=(0.1, 0.9), gamma=1.4),
        PrepSettings(edges="none", blur_sigma=0.0),
    ],
)
def test_window_prepare_equals_whole_plate_inside(settings):
    """Inside the snap window every prepared image equals the whole plate's; the
    energy up to its normalisation (to the window's largest value: with the default
    gradient energy the plate's strongest edge is the subject's, so it is equal too)."""
    rgb = _plate()
    whole = prepare(rgb, settings)
    win = FrameWindow(rgb.shape[:2], ["dense"], _flow())
    got = win.prepare(rgb, settings, [_snake()], [SnakeParams()])
    m = int(snap_margin([SnakeParams()]))
    x0, y0 = (_snake().min(axis=0) - m).astype(int) + 1
    x1, y1 = (_snake().max(axis=0) + m).astype(int) - 1
    assert 0 < win.area[-1] < 0.6  # the window is a part of the plate
    for name in ("intensity", "energy", "hue", "saturation", "grey"):
        a, b = getattr(got, name), getattr(whole, name)
        assert a.shape == b.shape
        a, b = a[y0:y1, x0:x1], b[y0:y1, x0:x1]
        if name == "energy":
            scale = 1.0 if settings.edges == "gradient" else b.max() / a.max()
            a = a * scale
        np.testing.assert_allclose(a, b, atol=1e-6, err_msg=name)
    assert np.all(got.energy[:, : max(0, x0 - m)] == 0)  # outside the window: nothing


def test_window_energy_normalised_to_the_window():
    """With a stronger edge outside the window, the window's energy is the whole
    plate's divided by its largest value in the window (module docstring)."""
    rgb = _plate(bright_corner=True)
    whole = prepare(rgb, PrepSettings())
    got = FrameWindow(rgb.shape[:2], ["dense"], _flow()).prepare(
        rgb, PrepSettings(), [_snake()], [SnakeParams()]
    )
    inside = got.energy > 0
    scale = whole.energy[inside].max()
    assert scale < 0.9  # the corner's edge is the plate's strongest
    np.testing.assert_allclose(got.energy[inside], whole.energy[inside] / scale, atol=1e-5)


def _flow():
    from fauna_usd.contours.dense import FlowSettings

    return FlowSettings()


def test_greys_cover_the_dense_flow_region_and_refill_the_previous_frame():
    from fauna_usd.contours.dense import DenseFlow

    a, b = _plate(seed=1), np.roll(_plate(seed=1), 4, axis=1)
    win = FrameWindow(a.shape[:2], ["dense"], _flow())
    pts = _snake()
    g_a, _ = win.greys(a, PrepSettings(), [pts - [60, 0]])  # the previous frame's window is elsewhere
    g_b, prev = win.greys(b, PrepSettings(), [pts], g_a)
    assert not np.array_equal(prev, g_a)  # refilled from the previous plate over the new window
    whole = DenseFlow(plate_grey(a), plate_grey(b), [pts]).carry(pts)
    got = DenseFlow(prev, g_b, [pts]).carry(pts)
    np.testing.assert_array_equal(got.points, whole.points)
    np.testing.assert_array_equal(got.error, whole.error)
    assert flow_margin(["model"], _flow()) > flow_margin(["dense"], _flow())


def test_plate_grey_is_prep_grey_and_apron_grows_with_the_filters():
    rgb = np.random.default_rng(3).random((30, 40, 3)).astype(np.float32) * 1.2 - 0.1
    np.testing.assert_array_equal(plate_grey(rgb), prepare(rgb).grey)
    assert prep_apron(PrepSettings(median=7, blur_sigma=2.0)) > prep_apron(PrepSettings())
    assert prep_apron(PrepSettings(edges="canny")) > prep_apron(PrepSettings())


def test_disabled_window_prepares_the_whole_plate_once():
    rgb = _plate()
    win = FrameWindow(rgb.shape[:2], ["dense"], _flow(), enabled=False)
    grey, _ = win.greys(rgb, PrepSettings(), [_snake()])
    got = win.prepare(rgb, PrepSettings(), [_snake()], [SnakeParams()])
    whole = prepare(rgb)
    assert got.grey is grey
    np.testing.assert_array_equal(got.energy, whole.energy)


def test_prefetch_reads_ahead_on_one_thread_and_raises_at_the_bad_frame():
    loaded, threads = [], set()

    def load(path, frame):
        threads.add(threading.current_thread().name)
        loaded.append(frame)
        if frame == 3:
            raise PlateError(f"{path}: truncated or corrupt image (frame {frame})")
        return np.full((2, 2, 3), frame, np.float32)

    pf = Prefetch(lambda f: f"/plates/f.{f:04d}.png", load)
    pf.plan([1, 2, 3, 4])
    assert pf.read(1)[0, 0, 0] == 1
    assert pf.read(2)[0, 0, 0] == 2
    with pytest.raises(PlateError, match=r"f\.0003\.png.*frame 3"):
        pf.read(3)
    pf.close()
    pf.close()
    assert loaded[:3] == [1, 2, 3] and len(loaded) <= 4  # one frame ahead at most
    assert threads == {"fauna-prefetch_0"}
    off = Prefetch(lambda f: f, lambda p, f: threading.current_thread().name, enabled=False)
    assert off.read(5) == threading.current_thread().name


def test_track_with_window_matches_whole_plate(tmp_path):
    """A synthetic human shot whose subject fills part of the plate: the track
    with the window (and read-ahead) against the whole plate."""
    from conftest import shared_data

    import fauna_usd.stage  # noqa: F401
    from fauna_usd.mocap import load_motion
    from fauna_usd.stage.shot import Shot
    from fauna_usd.synth import synth
    from fauna_usd.track import TrackOptions, track
    from fauna_usd.track_state import TrackState

    synth(
        load_motion(shared_data("mocap", "cmu", "01_01.bvh")),
        tmp_path / "a",
        count=6,
        step=4,
        size=(480, 270),
        margin=0.25,
    )
    import shutil

    shutil.copytree(tmp_path / "a", tmp_path / "b")
    areas = []
    close = TrackState.close

    def keep(self):
        areas.extend(self.window.area)
        close(self)

    TrackState.close = keep
    try:
        track(Shot.open(tmp_path / "a"), TrackOptions(occlusion="analytic"))
    finally:
        TrackState.close = close
    track(Shot.open(tmp_path / "b"), TrackOptions(occlusion="analytic", window=False, prefetch=False))
    assert 0 < np.mean(areas) < 0.7
    from pxr import Sdf

    from fauna_usd.stage.solve_io import SolveWriter  # noqa: F401

    la, lb = (Sdf.Layer.FindOrOpen(str(tmp_path / s / "solve.usda")) for s in "ab")
    worst, n = 0.0, 0

    def walk(spec):
        nonlocal worst, n
        for attr in spec.attributes:
            if "oints" not in attr.name:
                continue
            for t in la.ListTimeSamplesForPath(attr.path):
                d = np.abs(
                    np.asarray(la.QueryTimeSample(attr.path, t))
                    - np.asarray(lb.QueryTimeSample(attr.path, t))
                )
                worst, n = max(worst, float(d.max())), n + 1
        for c in spec.nameChildren:
            walk(c)

    walk(la.pseudoRoot)
    assert n > 0
    assert worst < 0.05, f"window moved a tracked point by {worst:.3f} px"


def test_grouped_flow_carries_each_snake_by_its_group_region():
    from fauna_usd.contours.dense import DenseFlow
    from fauna_usd.window import GroupedFlow, flow_groups

    a = _plate(h=300, w=400, seed=2)
    b = np.roll(a, (2, 3), axis=(0, 1))
    ga, gb = plate_grey(a), plate_grey(b)
    left, right = _snake() * 0.5 + [-30, 20], _snake() * 0.5 + [230, 150]  # far apart
    near = left + [10, 5]  # overlapping the left one's region
    flow = GroupedFlow(ga, gb, [left, right, near])
    assert len(flow.groups) == 2
    assert sum((g[0][2] - g[0][0]) * (g[0][3] - g[0][1]) for g in flow.groups) < 0.5 * np.prod(ga.shape)
    alone = DenseFlow(ga, gb, [right]).carry(right)
    np.testing.assert_array_equal(flow.carry(right).points, alone.points)
    group = DenseFlow(ga, gb, [left, near]).carry(left)
    np.testing.assert_array_equal(flow.carry(left).points, group.points)
    # Merging: boxes are joined only while the union costs no more than the parts.
    assert [g[1] for g in flow_groups([(0, 0, 10, 10), (5, 0, 15, 10), (100, 100, 110, 110)])] == [
        [2],
        [0, 1],
    ]


def test_scaled_flow_carries_in_plate_pixels():
    """The flow at a working scale (a tall plate) finds the plate's motion in plate
    pixels, with errors in plate pixels; plates up to FLOW_HEIGHT rows flow at full size."""
    from fauna_usd.contours.dense import FlowSettings
    from fauna_usd.window import FLOW_HEIGHT, GroupedFlow, ScaledFlow

    rng = np.random.default_rng(4)
    a = cv2.GaussianBlur((rng.random((1080, 1440)) * 255).astype(np.uint8), (0, 0), 4)
    a = cv2.normalize(a, None, 0, 255, cv2.NORM_MINMAX)
    b = np.roll(a, (6, -8), axis=(0, 1))
    pts = _snake() * 3 + [300, 200]
    got = ScaledFlow(a, b, [pts], FLOW_HEIGHT / 1080, settings=FlowSettings()).carry(pts)
    np.testing.assert_allclose(got.points, pts + [-8, 6], atol=0.5)
    assert np.median(got.error) < 0.5
    win = FrameWindow((1080, 1440), ["dense"], FlowSettings())
    assert isinstance(win.dense_flow(a, b, [pts], FlowSettings()), ScaledFlow)
    small = FrameWindow((480, 640), ["dense"], FlowSettings())
    assert isinstance(small.dense_flow(a[:480, :640], b[:480, :640], [pts / 3], FlowSettings()), GroupedFlow)


def test_window_images_are_reused_in_turn_and_cleared_outside_the_new_window():
    rgb = _plate()
    whole = prepare(rgb)
    win = FrameWindow(rgb.shape[:2], ["dense"], _flow())
    here, there = _snake() * 0.4 + [-20, -30], _snake() * 0.4 + [120, 100]
    first = win.prepare(rgb, PrepSettings(), [here], [SnakeParams()])
    kept = first.energy.copy()
    second = win.prepare(rgb, PrepSettings(), [there], [SnakeParams()])
    np.testing.assert_array_equal(first.energy, kept)  # still valid while the next frame is prepared
    third = win.prepare(rgb, PrepSettings(), [there], [SnakeParams()])
    assert third.energy is first.energy  # reused two calls later
    for got in (second, third):
        on = got.grey > 0
        assert on.any() and not on[: int(here[:, 1].max()) - 20, : int(here[:, 0].max()) - 20].any()
        np.testing.assert_array_equal(got.grey[on], whole.grey[on])
