"""`fauna-usd track SHOT` re-tracks from the earliest frame whose inputs changed, with the
result of a full track; `--all` re-tracks every frame. Real shots on disk, the CLI as a
subprocess."""

import re

import numpy as np
import pytest
from conftest import FIGURE_FRAMES, copy_shot, run_cli
from pxr import Sdf

from fauna_usd.stage.shot import Shot

N = FIGURE_FRAMES
#: Options every track of these tests runs with (the same each time: a change is a full run);
#: the re-track from the changed frame is the one-way track's (a two-way track's backward pass
#: reaches back from its last reset frame), so the tests name it, and the two-way tests add
#: ``--both-ways`` in its place.
OPTS = ("--occlusion", "analytic")


def _opts(*args):
    return (*OPTS, *args) if "--both-ways" in args else (*OPTS, "--one-way", *args)


@pytest.fixture(scope="module")
def tracked(figure24, tmp_path_factory):
    """The figure shot with a third key (frame 12), tracked once (read-only: tests copy it)."""
    shot_dir = copy_shot(figure24 / "shot", tmp_path_factory.mktemp("incremental") / "shot")
    run_cli("key", shot_dir, "--frame", "12", check=True)
    run_cli("track", shot_dir, *_opts(), check=True)
    return shot_dir


def _copy(src, tmp_path, name):
    return copy_shot(src, tmp_path / name)


def _track(shot_dir, *args):
    out = run_cli("track", shot_dir, *_opts(*args), check=True).stdout
    m = re.search(r"tracked (\d+) frames", out)
    return out, int(m.group(1)) if m else 0


def _samples(shot_dir) -> dict:
    """Every time sample of every attribute in solve.usda: {(path, time): value}."""
    layer = Sdf.Layer.FindOrOpen(str(shot_dir / "solve.usda"))
    out = {}

    def visit(spec):
        for a in spec.attributes:
            for t in layer.ListTimeSamplesForPath(a.path):
                out[(str(a.path), t)] = np.array(layer.QueryTimeSample(a.path, t))
        for c in spec.nameChildren:
            visit(c)

    for root in layer.rootPrims:
        visit(root)
    return out


def _assert_same_solve(a, b):
    sa, sb = _samples(a), _samples(b)
    assert sa.keys() == sb.keys()
    for k in sa:
        np.testing.assert_array_equal(sa[k], sb[k], err_msg=str(k))


def _both(tracked, tmp_path, edit):
    """Apply ``edit(shot_dir)`` to two copies; re-track one as is, the other with --all."""
    inc, full = _copy(tracked, tmp_path, "inc"), _copy(tracked, tmp_path, "full")
    edit(inc)
    edit(full)
    out, n = _track(inc)
    _, n_full = _track(full, "--all")
    assert n_full == N
    _assert_same_solve(inc, full)
    return out, n


def test_nothing_changed_nothing_retracked(tracked, tmp_path):
    shot_dir = _copy(tracked, tmp_path, "same")
    out, n = _track(shot_dir)
    assert n == 0 and "nothing to re-track: no input changed since the last track" in out
    out, n = _track(shot_dir, "--all")
    assert n == N and "re-tracking" not in out


def test_a_correction_retracks_from_its_frame_with_the_full_result(tracked, tmp_path):
    def correct(shot_dir):
        run_cli("filter", shot_dir, "--mean", "3", check=True)  # derived from the old solve
        run_cli(
            "snake",
            "move",
            shot_dir,
            "--name",
            "b_top",
            "--frame",
            "16",
            "--by",
            "1,0",
            "--layer",
            "corrections",
            check=True,
        )

    out, n = _both(tracked, tmp_path, correct)
    assert "re-tracking from frame 16 (user points of snake b_top changed)" in out
    assert n == N - 16 + 1


def test_a_key_change_retracks_from_after_the_previous_key(tracked, tmp_path):
    seg = Shot.open(tracked).model.hierarchy.names[2]

    def rekey(shot_dir):
        run_cli("key", shot_dir, "--frame", str(N), "--segment", seg, "--rotate", "0,0,5", check=True)

    out, n = _both(tracked, tmp_path, rekey)
    # Slerp changes the poses after the previous key (12) only. The key pose at 12 itself may
    # differ in the sign of a zero (0 * q24 added in): the track reads it, so it is re-tracked.
    start = int(re.search(r"re-tracking from frame (\d+) \(key poses changed\)", out).group(1))
    assert start in (12, 13) and n == N - start + 1


def test_a_changed_option_or_setting_retracks_everything(tracked, tmp_path):
    shot_dir = _copy(tracked, tmp_path, "options")
    out, n = _track(shot_dir, "--solve-tolerance", "0.02")
    assert n == N and "re-tracking all frames (the track options changed)" in out
    run_cli("track", shot_dir, *_opts(), check=True)
    shot = Shot.open(shot_dir)
    with shot.editing("corrections"):
        shot.stage.GetPrimAtPath("/Shot/Snakes/c_end").GetAttribute("fauna:weight:length").Set(0.5)
    shot.save("corrections")
    out, n = _track(shot_dir)
    # The snake is tracked from frame 1: its settings are read there.
    assert n == N and "re-tracking all frames (settings of snake c_end changed)" in out


def test_two_way_change_before_the_last_reset_retracks_everything(tracked, tmp_path):
    shot_dir = _copy(tracked, tmp_path, "both")
    run_cli("track", shot_dir, *_opts("--both-ways"), check=True)
    run_cli(
        "snake",
        "move",
        shot_dir,
        "--name",
        "b_top",
        "--frame",
        "16",
        "--by",
        "1,0",
        "--layer",
        "corrections",
        check=True,
    )
    out, n = _track(shot_dir, "--both-ways")
    assert n == N and "reaches the backward pass from frame 24" in out


def test_two_way_change_after_the_last_reset_retracks_forward_only(tracked, tmp_path):
    """Keys at 1 and 12 only (the last reset 12): disabling a snake from frame 20 re-tracks
    20.. with no backward pass, and the solve equals a full two-way track."""
    base = _copy(tracked, tmp_path, "base")
    shot = Shot.open(base)
    with shot.editing("setup"):
        for i, p in enumerate(shot.segment_paths):
            prim = shot.stage.GetPrimAtPath(p)
            prim.GetAttribute("fauna:keyRotation").ClearAtTime(N)
            if i == 0:
                prim.GetAttribute("fauna:keyTranslation").ClearAtTime(N)
    shot.save("setup")
    run_cli("track", base, *_opts("--both-ways"), check=True)

    def disable(shot_dir):
        s = Shot.open(shot_dir)
        with s.editing("corrections"):
            s.stage.GetPrimAtPath("/Shot/Snakes/c_end").GetAttribute("fauna:enabled").Set(False, 20)
        s.save("corrections")

    inc, full = _copy(base, tmp_path, "inc2"), _copy(base, tmp_path, "full2")
    disable(inc)
    disable(full)
    out, n = _track(inc, "--both-ways")
    assert "re-tracking from frame 20 (enable flags of snake c_end changed)" in out
    assert n == N - 20 + 1 and "backward" not in out
    _track(full, "--both-ways", "--all")
    _assert_same_solve(inc, full)
