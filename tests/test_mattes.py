"""Mattes (issue 14 item 3): ingest --mattes, the matte verb, the keyer, the background model,
the validate rule and the matte's term in the snakes' edge energy.

Real parts: real shots on disk made by the CLI, real PNG files through OpenImageIO,
OpenCV's keying and background models on generated clips whose truth is known.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run_cli, write_plates


def _iou(a, b) -> float:
    a, b = np.asarray(a) > 0.5, np.asarray(b) > 0.5
    return float((a & b).sum() / max((a | b).sum(), 1))


def _disc(size, k, first=1):
    """The moving disc of conftest.write_plates at frame index k (bool (H, W))."""
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    return (xx - (w * 0.3 + k)) ** 2 + (yy - h / 2) ** 2 < (h / 4) ** 2


def _write_mattes(folder, count, size=(64, 48), first=1, pattern="m.{:04d}.png"):
    from fauna_usd.mattes import write_matte

    folder.mkdir(parents=True, exist_ok=True)
    for k in range(count):
        write_matte(folder / pattern.format(first + k), _disc(size, k).astype(np.float32))


# --- ingest --mattes -------------------------------------------------------------------------


def test_ingest_with_mattes_records_them_on_the_plate(tmp_path):
    from fauna_usd.stage.mattes_io import matte_paths, read_shot_matte
    from fauna_usd.stage.shot import Shot

    write_plates(tmp_path / "plates", 12)
    _write_mattes(tmp_path / "roto", 12)
    shot_dir = tmp_path / "shot"
    run_cli(
        "ingest",
        tmp_path / "plates/f.####.png",
        "--out",
        shot_dir,
        "--mattes",
        tmp_path / "roto/m.####.png",
        check=True,
    )
    shot = Shot.open(shot_dir)
    paths = matte_paths(shot)
    assert sorted(paths) == list(range(1, 13))
    assert all(p.parent == (shot_dir / "mattes").resolve() and p.is_file() for p in paths.values())
    attr = shot.plate_prim.GetAttribute("fauna:matte")
    assert attr.Get(5).path == "./mattes/matte.0005.png"  # relative, inside the shot
    for f in (1, 7, 12):
        assert np.array_equal(read_shot_matte(shot, f) > 0.5, _disc((64, 48), f - 1))
    v = run_cli("validate", shot_dir)
    assert v.returncode == 0, v.stdout + v.stderr
    assert "mattes    12 frames" in run_cli("info", shot_dir, check=True).stdout


def test_ingest_frames_takes_the_mattes_of_those_frames(tmp_path):
    from fauna_usd.stage.mattes_io import matte_paths, read_shot_matte
    from fauna_usd.stage.shot import Shot

    write_plates(tmp_path / "plates", 12)
    _write_mattes(tmp_path / "roto", 12)
    run_cli(
        "ingest",
        tmp_path / "plates",
        "--out",
        tmp_path / "s",
        "--frames",
        "4:6",
        "--mattes",
        tmp_path / "roto",
        check=True,
    )
    shot = Shot.open(tmp_path / "s")
    assert sorted(matte_paths(shot)) == [4, 5, 6]
    assert np.array_equal(read_shot_matte(shot, 5) > 0.5, _disc((64, 48), 4))


@pytest.mark.parametrize(
    "bad, words",
    [
        ("gap", ["gap in the frame sequence", "frame 5", "m.####.png"]),
        ("short", ["no matte for frame 11", "m.####.png", "1..10"]),
        ("size", ["m.0007.png", "frame 7", "32x24", "expected 64x48"]),
        ("count", ["13 mattes", "12 plate frames"]),
        ("corrupt", ["m.0003.png", "matte"]),
    ],
)
def test_ingest_refuses_bad_mattes_naming_file_and_frame(tmp_path, bad, words):
    from fauna_usd.mattes import write_matte

    write_plates(tmp_path / "plates", 12)
    roto = tmp_path / "roto"
    _write_mattes(roto, 12)
    if bad == "gap":
        (roto / "m.0005.png").unlink()
    elif bad == "short":
        (roto / "m.0011.png").unlink()
        (roto / "m.0012.png").unlink()
    elif bad == "size":
        write_matte(roto / "m.0007.png", np.ones((24, 32), np.float32))
    elif bad == "count":
        write_matte(roto / "m.0013.png", np.ones((48, 64), np.float32))
    else:
        (roto / "m.0003.png").write_bytes((roto / "m.0003.png").read_bytes()[:40])
    r = run_cli("ingest", tmp_path / "plates", "--out", tmp_path / "shot", "--mattes", roto / "m.####.png")
    assert r.returncode == 1, r.stdout + r.stderr
    err = r.stderr.strip().splitlines()[-1]
    assert err.startswith("fauna-usd ingest: error:"), err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "shot").exists()  # nothing half-written


# --- the keyer ---------------------------------------------------------------------------------


def _screen_frame(screen: str, seed=0, size=(160, 120)):
    """A lit screen with a falloff and noise, and a subject: skin, a dark suit of the screen's
    own hue, a red glove; returns (rgb, truth)."""
    rng = np.random.default_rng(seed)
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    light = 0.75 + 0.2 * np.cos(xx / w * np.pi - 0.5)  # uneven lighting across the screen
    img = np.zeros((h, w, 3), np.float32)
    k = 2 if screen == "blue" else 1
    img[..., k] = light
    img[..., [c for c in range(3) if c != k]] = 0.12 * light[..., None]
    truth = np.zeros((h, w), bool)
    body = ((xx - 80) / 18.0) ** 2 + ((yy - 70) / 40.0) ** 2 < 1
    head = (xx - 80) ** 2 + (yy - 24) ** 2 < 11**2
    glove = (xx - 112) ** 2 + (yy - 70) ** 2 < 7**2
    arm = (np.abs(yy - 70) < 4) & (xx > 80) & (xx < 110)
    suit = np.zeros(3, np.float32)
    suit[k] = 0.15  # dark, the screen's hue (like the dancer's suit)
    suit[[c for c in range(3) if c != k]] = 0.06
    img[body | arm] = suit
    img[head] = (0.85, 0.65, 0.5)
    img[glove] = (0.8, 0.1, 0.1)
    truth = body | head | glove | arm
    img += rng.normal(0, 0.02, img.shape).astype(np.float32)
    return np.clip(img, 0, 1), truth


@pytest.mark.parametrize("screen", ["blue", "green"])
def test_keyer_keys_a_generated_screen_frame(screen):
    from fauna_usd.mattes import key_threshold, screen_key

    rgb, truth = _screen_frame(screen)
    m = screen_key(rgb, screen)
    assert m.dtype == np.float32 and m.shape == truth.shape
    assert _iou(m, truth) >= 0.95, _iou(m, truth)
    # One threshold for a shot (several frames together) does as well on each.
    frames = [_screen_frame(screen, seed=s) for s in range(3)]
    t = key_threshold([f for f, _ in frames], screen)
    assert 0.1 < t < 0.7
    for f, tr in frames:
        assert _iou(screen_key(f, screen, threshold=t), tr) >= 0.95
    # The other screen's keyer keys nothing sensible: the test can fail.
    other = "green" if screen == "blue" else "blue"
    assert _iou(screen_key(rgb, other), truth) < 0.5


# --- the background model -------------------------------------------------------------------------


def _locked_off_clip(n=30, size=(160, 120), seed=1):
    """A static textured background (fixed noise) and a subject crossing it; (frames, truths)."""
    from fauna_usd.render import cluttered_background

    rng = np.random.default_rng(seed)
    w, h = size
    bg = cluttered_background(w, h, seed=seed).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w]
    frames, truths = [], []
    for k in range(n):
        cx, cy = 25 + 110 * k / (n - 1), 60 + 15 * np.sin(k / 4)
        fg = (((xx - cx) / 14.0) ** 2 + ((yy - cy) / 30.0) ** 2) < 1
        img = bg.copy()
        img[fg] = (0.9, 0.75, 0.55)
        img += rng.normal(0, 0.015, img.shape).astype(np.float32)
        frames.append(np.clip(img, 0, 1))
        truths.append(fg)
    return frames, truths


@pytest.mark.parametrize("method, floor", [("median", 0.95), ("mog2", 0.95)])
def test_background_model_finds_the_moving_subject(method, floor):
    from fauna_usd.mattes import background_mattes

    frames, truths = _locked_off_clip()
    got = dict(background_mattes(lambda f: frames[f], range(len(frames)), method=method))
    assert sorted(got) == list(range(len(frames)))
    ious = [_iou(got[f], truths[f]) for f in got]
    assert np.mean(ious) >= floor and min(ious) >= floor - 0.15, (method, np.round(ious, 2))


def test_background_model_fails_where_the_subject_stands_still():
    """The stated limit: a subject that never moves is background (IoU near 0)."""
    from fauna_usd.mattes import background_mattes

    frames, truths = _locked_off_clip()
    still = [frames[10]] * 20
    got = dict(background_mattes(lambda f: still[f], range(20)))
    assert max(_iou(m, truths[10]) for m in got.values()) < 0.2


# --- the matte verb ------------------------------------------------------------------------------


@pytest.fixture
def blue_shot(tmp_path):
    from fauna_usd.images import write_image

    (tmp_path / "plates").mkdir()
    truths = []
    for k in range(6):
        rgb, tr = _screen_frame("blue", seed=k)
        write_image(tmp_path / "plates" / f"f.{k + 1:04d}.png", rgb)
        truths.append(tr)
    run_cli("ingest", tmp_path / "plates", "--out", tmp_path / "shot", check=True)
    return tmp_path / "shot", truths


def test_matte_verb_keys_shows_weights_and_clears(blue_shot):
    from fauna_usd.stage.mattes_io import matte_paths, read_shot_matte
    from fauna_usd.stage.shot import Shot

    shot_dir, truths = blue_shot
    r = run_cli("matte", shot_dir, "--key", "blue", check=True)
    assert "wrote 6 mattes" in r.stdout
    shot = Shot.open(shot_dir)
    assert sorted(matte_paths(shot)) == list(range(1, 7))
    for f in range(1, 7):
        assert _iou(read_shot_matte(shot, f), truths[f - 1]) >= 0.95
    assert run_cli("validate", shot_dir).returncode == 0
    assert "mattes at 6 of 6 frames" in run_cli("matte", shot_dir, "--show", check=True).stdout
    run_cli("matte", shot_dir, "--weight", "0.5", check=True)
    assert Shot.open(shot_dir).plate_prim.GetAttribute("fauna:prep:matteWeight").Get() == 0.5
    # Snakes track with the mattes (a short snakes-only track runs).
    run_cli(
        "snake", "add", shot_dir, "--name", "a", "--frame", 1, "--points", "62,40 62,60 62,80", check=True
    )
    run_cli("track", shot_dir, "--snakes-only", check=True)
    run_cli("matte", shot_dir, "--clear", check=True)
    assert matte_paths(Shot.open(shot_dir)) == {} and not (shot_dir / "mattes").exists()


def test_matte_verb_from_a_sequence_and_its_errors(tmp_path):
    from fauna_usd.mattes import write_matte
    from fauna_usd.stage.mattes_io import matte_paths
    from fauna_usd.stage.shot import Shot

    write_plates(tmp_path / "plates", 12)
    run_cli("ingest", tmp_path / "plates", "--out", tmp_path / "shot", check=True)
    _write_mattes(tmp_path / "roto", 12)
    write_matte(tmp_path / "roto" / "m.0009.png", np.ones((10, 10), np.float32))
    r = run_cli("matte", tmp_path / "shot", "--from", tmp_path / "roto/m.####.png")
    assert r.returncode == 1 and "m.0009.png" in r.stderr and "frame 9" in r.stderr, r.stderr
    assert matte_paths(Shot.open(tmp_path / "shot")) == {}  # nothing recorded
    _write_mattes(tmp_path / "roto", 12)
    run_cli("matte", tmp_path / "shot", "--from", tmp_path / "roto/m.####.png", check=True)
    assert sorted(matte_paths(Shot.open(tmp_path / "shot"))) == list(range(1, 13))
    r = run_cli("matte", tmp_path / "shot", "--key", "blue", "--background")
    assert r.returncode == 1 and "one of" in r.stderr


# --- validate ------------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", ["missing", "size"])
def test_validate_names_a_bad_matte_and_its_frame(tmp_path, bad):
    from fauna_usd.mattes import write_matte

    write_plates(tmp_path / "plates", 6)
    _write_mattes(tmp_path / "roto", 6)
    shot = tmp_path / "shot"
    run_cli("ingest", tmp_path / "plates", "--out", shot, "--mattes", tmp_path / "roto", check=True)
    if bad == "missing":
        (shot / "mattes" / "matte.0004.png").unlink()
    else:
        write_matte(shot / "mattes" / "matte.0004.png", np.ones((20, 20), np.float32))
    v = run_cli("validate", shot)
    assert v.returncode == 1
    lines = [ln for ln in v.stdout.splitlines() if ln.startswith("error: [matte] /Shot/Plate.fauna:matte")]
    assert lines and "frame 4" in lines[0], v.stdout
    assert ("does not exist" if bad == "missing" else "20x20") in lines[0]
    t = run_cli("track", shot, "--snakes-only")
    assert t.returncode == 1 and "[matte]" in t.stderr


# --- the edge term ------------------------------------------------------------------------------


def test_matte_outline_wins_over_a_stronger_background_edge():
    """A weak subject edge at x = 40 and a strong background edge 6 px outside it, a snake
    started 2 px outside the subject (a 2 px blur, so both edges are within reach): it snaps
    to the background edge without the matte and to the subject's with it."""
    from fauna_usd.contours.params import SnakeParams
    from fauna_usd.contours.snap import snap_to_edges
    from fauna_usd.prep import PrepSettings, add_matte_edges, prepare

    h, w = 96, 96
    img = np.full((h, w, 3), 0.30, np.float32)
    img[:, :40] = 0.38  # the subject, low contrast
    img[:, 46:] = 0.90  # a bright background wall
    matte = np.zeros((h, w), np.float32)
    matte[:, :40] = 1.0
    settings = PrepSettings(blur_sigma=2.0)
    plain = prepare(img, settings)
    with_matte = add_matte_edges(plain, matte, settings)
    assert with_matte.energy.max() == pytest.approx(1.0)
    start = np.stack([np.full(9, 42.0), np.linspace(20, 76, 9)], axis=1)
    # The paper's snap (side term off): the side term would learn its two sides where the
    # snake starts, on the background strip, which is not what this test is about.
    paper = SnakeParams(side=0.0, keep_spacing=False)
    x_plain = snap_to_edges(start, plain, paper)[:, 0]
    x_matte = snap_to_edges(start, with_matte, paper)[:, 0]
    assert np.abs(x_plain - 46).mean() < 1.0, x_plain  # the strong background edge
    assert np.abs(x_matte - 40).mean() < 1.0, x_matte  # the subject's outline
    assert add_matte_edges(plain, None, settings) is plain
    assert add_matte_edges(plain, matte, PrepSettings(matte_weight=0)) is plain
