"""The solve over a key interval (fauna_usd.track_interval, TrackOptions.interval_sweeps).

One behaviour a test: a frame's prior target mixes its neighbours' corrections of the keys by
the expected errors; the key prior's weight falls toward the middle of the interval and rises
with the forward contours' drift measured at the far key; key frames are never re-solved;
the incremental restart goes back to the interval's first frame; end to end the interval
track is not worse than the one-way track on a generated motion.
"""

from __future__ import annotations

import numpy as np

from fauna_usd import rotations as rot
from fauna_usd.kinematics import Hierarchy, forward_kinematics
from fauna_usd.projection import ImagePlane
from fauna_usd.results import FrameResult, SnakeResult
from fauna_usd.track_interval import IntervalSolve, PendingFrame, interval_start


class _Fit:
    def __init__(self, t, r):
        self.root_translation, self.rotations, self.residuals, self.world = t, r, {}, None


def _identity(n=2):
    return np.tile([0.0, 0, 0, 1], (n, 1))


def _item(f, turn_deg, held, tip=1.0, evidence=None, misfit2=None, residual=None):
    """A frame whose solved segment 1 is turned ``turn_deg`` about Z from an identity key."""
    r = _identity()
    r[1] = rot.from_rotvec(np.array([0.0, 0.0, np.radians(turn_deg)]))
    snakes = {"s": SnakeResult(np.zeros((2, 2)), np.ones(2, bool), residual, None, None)}
    res = FrameResult(snakes=snakes, rotations=r, root_translate=np.zeros(3))
    solve = {"anchors": {"s": (np.array([1, 1]), np.zeros((2, 3)))}, "visible": {"s": np.ones(2, bool)}}
    return PendingFrame(
        f,
        res,
        (np.zeros(3), _identity()),
        solve=solve,
        tip_weights=np.full(2, tip),
        held=held,
        evidence=evidence,
        misfit2=misfit2,
    )


def _recording_solver(calls):
    def solve(pose, prior, **kw):
        calls.append(prior)
        return _Fit(np.asarray(pose[0]), np.asarray(pose[1]))

    return solve


def test_target_mixes_the_neighbours_corrections_by_expected_errors():
    calls = []
    iv = IntervalSolve(
        _recording_solver(calls),
        lambda r, t, w, tw: (r, t, w, tw),
        np.zeros(3),
        sweeps=1,
        key_turn=0.2,
        smooth_turn=0.1,
        translation_weight=1.0,
    )
    for f, deg, held in ((0, 0.0, True), (1, 50.0, False), (2, 20.0, True)):
        iv.add(_item(f, deg, held, tip=2.0))
    out = iv.flush()
    assert [it.frame for it in out] == [0, 1, 2]
    assert len(calls) == 1  # the key frames hold both ends
    target, _, w, tw = calls[0]
    rho = (0.2 / 0.1) ** 2  # two neighbours, each rho times the key's information
    share = 2 * rho / (1 + 2 * rho)
    got = np.degrees(rot.to_rotvec(target[1])[2])
    assert abs(got - share * 10.0) < 1e-6  # the neighbours' mean correction is 10 degrees
    assert np.allclose(w, 2.0 * (1 + 2 * rho))
    assert abs(tw - (1 + 2 * rho)) < 1e-9


def _drift_solve(offset_px: float):
    """Solve inputs of a 2-segment chain whose two points sit ``offset_px`` above their anchors
    at the (identity) key pose."""
    h = Hierarchy(
        names=["root", "arm"],
        parents=np.array([-1, 0]),
        rest_offsets=np.array([[0.0, 0, 0], [1.0, 0, 0]]),
        axes=np.array([[1.0, 0, 0], [1.0, 0, 0]]),
        lengths=np.array([1.0, 1.0]),
        influence=["own", "own"],
    )
    plane = ImagePlane(width=200, height=200, units_per_pixel=0.01)
    local = np.array([[0.5, 0.0, 0.0], [1.0, 0.0, 0.0]])
    wr, wp = forward_kinematics(h, _identity(), np.zeros(3))
    px = plane.world_to_pixels(wp[1] + local) - [0.0, offset_px]
    return {
        "hierarchy": h,
        "plane": plane,
        "plate_depth": 0.0,
        "anchors": {"s": (np.array([1, 1]), local)},
        "points": {"s": px},
        "visible": {"s": np.ones(2, bool)},
    }


def test_key_weight_falls_toward_the_middle_and_rises_with_drift():
    lengths = np.array([1.0, 1.0])
    calls = []
    n = 4

    def run(drift):
        calls.clear()
        iv = IntervalSolve(
            _recording_solver(calls),
            lambda r, t, w, tw: (r, t, w, tw),
            np.zeros(3),
            sweeps=1,
            key_turn=0.25,
            smooth_turn=None,  # no smoothness: the reweighed key prior alone
            translation_weight=1.0,
            lengths=lengths,
            units_per_pixel=0.01,
            drift=drift,
        )
        iv.add(_item(0, 0.0, True))
        for f in range(1, n):
            it = _item(f, 5.0, False, evidence=np.full(2, 10.0), misfit2=np.full(2, 1e-4))
            it.solve = _drift_solve(3.0 if f == n - 1 else 0.0)  # drifted by 3 px next to the key
            iv.add(it)
        end = _item(n, 0.0, True)
        end.user = frozenset({"s"})  # the user's points at the key frame: the frame before measures
        iv.add(end)
        iv.flush()
        return [c[2][1] for c in calls], [c[3] for c in calls]

    w, tw = run(drift=False)
    # Without drift: 10 * 1e-4 / (0.25^2 * 4ab/n^2): smallest at the middle, equal at 1 and 3.
    bridge = np.array([4 * a * (n - a) / n**2 for a in (1, 2, 3)])
    assert np.allclose(w, 10 * 1e-4 / (0.0625 * bridge))
    assert w[1] < w[0] and abs(w[0] - w[2]) < 1e-12
    assert np.allclose(tw, 1.0 / bridge)
    wd, _ = run(drift=True)
    rate = (3.0 * 0.01) ** 2 / (n - 1)  # squared drift per frame since the first key, plate units
    a = np.array([1, 2, 3])
    assert np.allclose(wd, 10 * (1e-4 + rate * a) / (0.0625 * bridge))
    assert wd[2] > wd[0]  # later frames trust the forward contours less


def test_drift_is_measured_at_the_key_frame_where_its_points_were_tracked():
    calls = []
    n = 4
    iv = IntervalSolve(
        _recording_solver(calls),
        lambda r, t, w, tw: (r, t, w, tw),
        np.zeros(3),
        sweeps=1,
        key_turn=0.25,
        smooth_turn=None,
        translation_weight=1.0,
        lengths=np.ones(2),
        units_per_pixel=0.01,
    )
    iv.add(_item(0, 0.0, True))
    for f in range(1, n):
        it = _item(f, 5.0, False, evidence=np.full(2, 10.0), misfit2=np.full(2, 1e-4))
        it.solve = _drift_solve(7.0)  # ignored: the key frame itself shows the drift
        iv.add(it)
    end = _item(n, 0.0, True)
    end.solve = _drift_solve(2.0)  # tracked points 2 px off the keyed pose
    iv.add(end)
    iv.flush()
    rate = (2.0 * 0.01) ** 2 / n
    bridge = np.array([4 * a * (n - a) / n**2 for a in (1, 2, 3)])
    got = [c[2][1] for c in calls]
    assert np.allclose(got, 10 * (1e-4 + rate * np.array([1, 2, 3])) / (0.0625 * bridge))


def test_an_open_interval_keeps_the_forward_solve():
    calls = []
    iv = IntervalSolve(
        _recording_solver(calls),
        lambda r, t, w, tw: (r, t, w, tw),
        np.zeros(3),
        sweeps=1,
        key_turn=0.25,
        smooth_turn=None,
        translation_weight=1.0,
        lengths=np.ones(2),
    )
    iv.add(_item(0, 0.0, True))
    iv.add(_item(1, 5.0, False, tip=3.0, evidence=np.ones(2), misfit2=np.ones(2)))
    iv.add(_item(2, 5.0, False, tip=3.0, evidence=np.ones(2), misfit2=np.ones(2)))
    out = iv.flush()
    assert not calls and [it.frame for it in out] == [0, 1, 2]  # no second key: nothing re-solved


def test_an_incremental_interval_track_equals_a_full_one(tmp_path):
    """The figure shot with a third key (frame 12), tracked with the interval solve; a correction
    at frame 16 re-tracks from frame 13 (after key 12), with the result of a full track."""
    import shutil

    import figure_shot
    from conftest import run_cli
    from test_track_incremental import _assert_same_solve

    shot = figure_shot.build(tmp_path / "b", n=24)
    run_cli("key", shot, "--frame", "12", check=True)
    opts = ("--occlusion", "analytic", "--one-way", "--interval-sweeps", "1")
    run_cli("track", shot, *opts, check=True)
    full = tmp_path / "full"
    shutil.copytree(shot, full)
    for d in (shot, full):
        run_cli("snake", "move", d, "--name", "b_top", "--frame", "16", "--by", "1,0",
                "--layer", "corrections", check=True)  # fmt: skip
    out = run_cli("track", shot, *opts, check=True).stdout
    run_cli("track", full, *opts, "--all", check=True)
    assert "re-tracking from frame 13 (user points of snake b_top changed at frame 16" in out
    assert "tracked 12 frames" in out
    _assert_same_solve(shot, full)


def test_incremental_restart_goes_back_to_the_interval_start():
    class _Inputs:
        rotation_keys = {0: (np.array([0, 30, 60]), None)}
        translation_keys = (np.array([0, 30, 60]), None)

    frames = range(0, 91)
    assert interval_start(_Inputs, frames, 45) == 31
    assert interval_start(_Inputs, frames, 31) == 31
    assert interval_start(_Inputs, frames, 30) == 1
    assert interval_start(_Inputs, range(10, 91), 20) == 10
    assert interval_start(_Inputs, frames, 75) == 75  # no key ahead: solved once, as tracked


# --- end to end ----------------------------------------------------------------------------
def _eval(shot, out):
    import json

    from conftest import run_cli

    run_cli("eval", shot, "--truth", shot / "truth.usda", "--json", out, check=True)
    return json.loads(out.read_text())["track"]


def _one_way_and_interval(tmp_path, synth_args):
    """Synth a shot, track a copy one way and the shot with ``--interval-sweeps 1`` (both ``--refine 0``)."""
    import shutil

    from conftest import run_cli

    shot = tmp_path / "shot"
    run_cli("synth", *synth_args, "--out", shot, "--snakes", "auto", "--size", "320x240", check=True)
    one = tmp_path / "one"
    shutil.copytree(shot, one)
    # Both with the closed-form passes alone (--refine 0), as the interval solve was measured:
    # with the joint refinement (the default since 2026-12-18) both tracks gain and the interval
    # solve adds little (131_01 slice: 63.6 mm / 20.68 deg against one way 65.2 / 20.66).
    run_cli("track", one, "--one-way", "--refine", "0", check=True)
    run_cli("track", shot, "--one-way", "--interval-sweeps", "1", "--refine", "0", check=True)
    return one, shot, _eval(one, tmp_path / "one.json"), _eval(shot, tmp_path / "e.json")


def _line(label, t, t1):
    return (
        f"\n{label}: interval {t['overall']['position_mm']:.1f} mm {t['overall']['angle_deg']:.2f} deg; "
        f"one way {t1['overall']['position_mm']:.1f} mm {t1['overall']['angle_deg']:.2f} deg"
    )


def test_interval_track_holds_the_keys_and_stays_near_the_one_way_track(tmp_path):
    """A generated motion (tests/test_key_prior.py), 61 frames, a key every 20. Here the interval
    solve is slightly worse than the one-way track (docs/design_notes/track.md: 137.8 mm /
    22.9 deg against 133.8 / 22.6; with ``--key-error-from-evidence`` in both, 2026-12-22
    evening, 125.0 / 20.88 against 120.6 / 20.43); the test holds it within 5 % and checks the
    key frames."""
    from test_key_prior import _write_bvh

    from fauna_usd.stage.model_io import read_poses
    from fauna_usd.stage.shot import Shot

    bvh = tmp_path / "jacks.bvh"
    _write_bvh(bvh)
    one, shot, t1, t = _one_way_and_interval(tmp_path, ["--motion", bvh, "--count", 61, "--keys-every", 20])
    print(_line("generated", t, t1))
    assert t["overall"]["angle_deg"] < 1.05 * t1["overall"]["angle_deg"]
    assert t["overall"]["position_mm"] < 1.05 * t1["overall"]["position_mm"]
    # Key frames hold both ends of each interval: the same pose either way.
    a, b = Shot.open(one), Shot.open(shot)
    for f in (1, 21, 41, 61):
        ra, qa = read_poses(a.stage, a.segment_paths, [f])
        rb, qb = read_poses(b.stage, b.segment_paths, [f])
        assert np.array_equal(ra, rb) and np.array_equal(qa, qb), f
