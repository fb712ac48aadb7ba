"""`validate` is the gate of `track`: each finding class, found by validate and refused by track.

Every case corrupts a copy of sample_stages/quadruped the way a user (or a broken tool) could,
then runs the CLI as a subprocess: `validate` exits 1 naming the rule, the prim or attribute and
the frame; `track` refuses with one line before writing anything.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from conftest import REPO, run_cli, write_plates
from pxr import Gf, Sdf, Usd

SAMPLE = REPO / "sample_stages" / "quadruped"
SNAKE = "/Shot/Snakes/spine0"
SEG = "/Shot/Creature/root/spine0"
GEO = "/Shot/Creature/root/spine0/spine1/neck/neck_geo"
NAN = math.nan


def _edit(shot, fn, layer="corrections"):
    """Author ``fn(stage)`` into ``layer`` of the shot and save it."""
    stage = Usd.Stage.Open(str(shot / "shot.usda"))
    target = Sdf.Layer.FindOrOpen(str(shot / f"{layer}.usda"))
    stage.SetEditTarget(Usd.EditTarget(target))
    fn(stage)
    target.Save()


def _set(path, name, value, time=None):
    def fn(stage):
        attr = stage.GetPrimAtPath(path).GetAttribute(name)
        assert attr, f"{path}.{name}"
        attr.Set(value) if time is None else attr.Set(value, time)

    return fn


def _truncate(shot):
    p = shot / "plates" / "f.0007.png"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _empty(shot):
    (shot / "plates" / "f.0005.png").write_bytes(b"")


def _wrong_size(shot):
    tmp = shot / "small"
    write_plates(tmp, 1, size=(32, 24))
    shutil.move(tmp / "f.0001.png", shot / "plates" / "f.0003.png")
    tmp.rmdir()


def _limits(stage):
    prim = stage.GetPrimAtPath(SEG)
    prim.GetAttribute("fauna:limits:enabled").Set(True)
    prim.GetAttribute("fauna:limits:min").Set(Gf.Vec3f(10, -30, -30))
    prim.GetAttribute("fauna:limits:max").Set(Gf.Vec3f(-10, 30, 30))


def _retype(stage):
    stage.GetPrimAtPath(SNAKE).SetTypeName("Xform")


def _ghost_anchors(stage):
    stage.DefinePrim("/Shot/Anchors/ghost", "FaunaAnchors")


def _off_plate(stage):
    attr = stage.GetPrimAtPath(SNAKE).GetAttribute("fauna:userPoints")
    pts = np.array(attr.Get(9), float)
    pts[2] = (1000.0, 50.0)
    attr.Set([Gf.Vec2f(*p) for p in pts], 9)


def _unknown_anchor_segment(stage):
    attr = stage.GetPrimAtPath("/Shot/Anchors/spine0").GetAttribute("fauna:segments")
    names = list(attr.Get(17))
    names[1] = "noSuchSegment"
    attr.Set(names, 17)


# (id, corruption: fn(stage) authored in corrections.usda, or ("file", fn(shot)),
#  rule, site, frame or None, words of the message)
CASES = [
    ("frame-empty", ("file", _empty), "frames", "/Shot/Plate.fauna:frame", 5, "empty (0 bytes)"),
    ("frame-truncated", ("file", _truncate), "frames", "/Shot/Plate.fauna:frame", 7, "truncated"),
    (
        "frame-wrong-size",
        ("file", _wrong_size),
        "frames",
        "/Shot/Plate.fauna:frame",
        3,
        "is 32x24, expected 320x240",
    ),
    (
        "key-rotation-nan",
        _set(SEG, "fauna:keyRotation", Gf.Quatf(NAN, 0, 0, 0), 1),
        "rotation",
        f"{SEG}.fauna:keyRotation",
        1,
        "not finite",
    ),
    (
        "key-rotation-zero",
        _set(SEG, "fauna:keyRotation", Gf.Quatf(0, 0, 0, 0), 17),
        "rotation",
        f"{SEG}.fauna:keyRotation",
        17,
        "has norm 0, expected 1",
    ),
    (
        "key-translation-nan",
        _set("/Shot/Creature/root", "fauna:keyTranslation", Gf.Vec3f(0, NAN, 0), 1),
        "key",
        "/Shot/Creature/root.fauna:keyTranslation",
        1,
        "not three finite numbers",
    ),
    (
        "ellipsoid-orientation-zero",
        _set(GEO, "fauna:orientation", Gf.Quatf(0, 0, 0, 0)),
        "rotation",
        f"{GEO}.fauna:orientation",
        None,
        "norm 0",
    ),
    (
        "radii-nan",
        _set(GEO, "fauna:radii", Gf.Vec3f(NAN, 0.1, 0.1)),
        "radii",
        f"{GEO}.fauna:radii",
        None,
        "not finite radii > 0",
    ),
    (
        "radii-zero",
        _set(GEO, "fauna:radii", Gf.Vec3f(0.1, 0, 0.1)),
        "radii",
        f"{GEO}.fauna:radii",
        None,
        "not finite radii > 0",
    ),
    (
        "length-nan",
        _set(SEG, "fauna:length", NAN),
        "model",
        f"{SEG}.fauna:length",
        None,
        "expected a finite length >= 0",
    ),
    (
        "length-negative",
        _set(SEG, "fauna:length", -0.2),
        "model",
        f"{SEG}.fauna:length",
        None,
        "expected a finite length >= 0",
    ),
    ("limits-reversed", _limits, "limits", f"{SEG}.fauna:limits:min", None, "exceeds"),
    (
        "weight-nan",
        _set(SNAKE, "fauna:weight:intensity", NAN),
        "snake-settings",
        f"{SNAKE}.fauna:weight:intensity",
        None,
        "expected a finite number in 0..1000",
    ),
    (
        "weight-negative",
        _set(SNAKE, "fauna:weight:length", -1.0),
        "snake-settings",
        f"{SNAKE}.fauna:weight:length",
        None,
        "in 0..1000",
    ),
    (
        "weight-huge",
        _set(SNAKE, "fauna:weight:hue", 1e9),
        "snake-settings",
        f"{SNAKE}.fauna:weight:hue",
        None,
        "in 0..1000",
    ),
    (
        "snap-iterations-huge",
        _set(SNAKE, "fauna:snapIterations", 2000000000),
        "snake-settings",
        f"{SNAKE}.fauna:snapIterations",
        None,
        "expected an integer in 0..10000",
    ),
    (
        "snap-iterations-negative",
        _set(SNAKE, "fauna:snapIterations", -3),
        "snake-settings",
        f"{SNAKE}.fauna:snapIterations",
        None,
        "0..10000",
    ),
    (
        "prep-median-even",
        _set("/Shot/Plate", "fauna:prep:median", 4),
        "prep",
        "/Shot/Plate.fauna:prep:median",
        None,
        "got 4, expected 0, 1 or an odd aperture",
    ),
    (
        "prep-gamma-zero",
        _set("/Shot/Plate", "fauna:prep:gamma", 0.0),
        "prep",
        "/Shot/Plate.fauna:prep:gamma",
        None,
        "got 0.0, expected > 0",
    ),
    (
        "prep-median-huge",
        _set("/Shot/Plate", "fauna:prep:median", 10001),
        "prep",
        "/Shot/Plate.fauna:prep:median",
        None,
        "got 10001, expected at most 255",
    ),
    (
        "user-point-off-plate",
        _off_plate,
        "snake",
        f"{SNAKE}.fauna:userPoints",
        9,
        "user point 2 at (1000, 50) is off the 320x240 plate",
    ),
    (
        "user-points-nan",
        _set(SNAKE, "fauna:userPoints", [Gf.Vec2f(NAN, 1), Gf.Vec2f(2, 2)], 25),
        "snake",
        f"{SNAKE}.fauna:userPoints",
        25,
        "NaN",
    ),
    (
        "snake-segment-unknown",
        _set(SNAKE, "fauna:segment", "noSuch"),
        "snake",
        f"{SNAKE}.fauna:segment",
        None,
        "unknown segment 'noSuch'",
    ),
    (
        "anchor-segment-unknown",
        _unknown_anchor_segment,
        "anchors",
        "/Shot/Anchors/spine0.fauna:segments",
        17,
        "unknown segment 'noSuchSegment' at frame 17",
    ),
    (
        "anchors-of-unknown-snake",
        _ghost_anchors,
        "anchors",
        "/Shot/Anchors/ghost",
        None,
        "anchors of an unknown snake 'ghost'",
    ),
    ("snake-retyped-xform", _retype, "snake-type", SNAKE, None, "is a Xform prim, expected a FaunaSnake"),
]


@pytest.fixture
def shot(tmp_path):
    dst = tmp_path / "quadruped"
    shutil.copytree(SAMPLE, dst)
    return dst


def _corrupt(shot, how):
    if isinstance(how, tuple):
        how[1](shot)
    else:
        _edit(shot, how)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_validate_finds_it_and_track_refuses(shot, case):
    _, how, rule, site, frame, words = case
    _corrupt(shot, how)
    v = run_cli("validate", shot)
    assert v.returncode == 1, v.stdout + v.stderr
    assert "Traceback" not in v.stderr
    at = "" if frame is None else f" frame {frame}"
    lines = [ln for ln in v.stdout.splitlines() if ln.startswith(f"error: [{rule}] {site}{at}:")]
    assert lines, v.stdout
    assert any(words in ln for ln in lines), lines

    before = (shot / "solve.usda").read_bytes()
    t = run_cli("track", shot, "--occlusion", "none")
    assert t.returncode == 1, t.stdout + t.stderr
    err = t.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in t.stderr, t.stderr
    assert "not ready to track" in err[0] and f"[{rule}]" in err[0] and "fauna-usd validate" in err[0]
    assert (shot / "solve.usda").read_bytes() == before  # nothing written


@pytest.mark.parametrize("sample", ["dancer", "playground", "quadruped"])
def test_bundled_samples_validate_clean(sample):
    from fauna_usd.stage.validate import check_for_track, validate_stage

    stage = Usd.Stage.Open(str(REPO / "sample_stages" / sample / "shot.usda"))
    assert [str(f) for f in validate_stage(stage)] == []
    assert check_for_track(stage) == []
    r = run_cli("validate", REPO / "sample_stages" / sample)
    assert r.returncode == 0 and "0 errors, 0 warnings" in r.stdout, r.stdout


def test_many_bad_frames_are_summarised(shot):
    for k in range(1, 11):
        (shot / "plates" / f"f.{k:04d}.png").write_bytes(b"")
    v = run_cli("validate", shot)
    lines = [ln for ln in v.stdout.splitlines() if ln.startswith("error: [frames]")]
    assert len(lines) == 6 and "5 more findings" in lines[-1], v.stdout


def test_snake_ranges_are_documented():
    from fauna_usd.contours.params import RANGES, SnakeParams

    fields = {"intensity", "hue", "gravity", "length", "angle", "snap_iterations"}
    assert set(RANGES) == fields
    doc = SnakeParams.__doc__
    for name in fields:
        lo, hi = RANGES[name]
        assert name in doc
        SnakeParams(**{name: lo})
        SnakeParams(**{name: hi})
        with pytest.raises(ValueError, match=f"{lo:g}..{hi:g}"):
            SnakeParams(**{name: hi * 2 + 1})
