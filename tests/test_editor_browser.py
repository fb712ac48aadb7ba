"""The editor page in a real browser: Debian's chromium driven by Playwright (sync API).

A real server on 127.0.0.1 (``fauna-usd edit SHOT --no-browser`` as its own process, on a
free port) over a copy of
sample_stages/quadruped; the page is used as a user would (clicks, drags, keys),
and what it did is read back from the layers on disk. Skipped only when chromium
or playwright is absent (tools/setup.sh installs both; ``playwright install``
cannot download browsers here, so Debian's chromium is used through executable_path).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette", reason="the editor needs the `edit` extra (starlette, uvicorn)")
sync_api = pytest.importorskip("playwright.sync_api", reason="the browser tests need playwright")

from editor_shot import copy_sample, fresh_shot, key_frames, lock_holder, user_points  # noqa: E402

CHROMIUM = next(
    (p for p in ("/usr/bin/chromium", "/usr/lib/chromium/chromium") if os.access(p, os.X_OK)), None
)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="Debian's chromium is not installed (apt-get install chromium; tools/setup.sh does it as root)",
)
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
#: Where the README's screenshot is written when FAUNA_UPDATE_SCREENSHOT=1.
SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "images" / "editor.png"


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        yield b
        b.close()


class _Served:
    """``fauna-usd edit SHOT --no-browser`` running as its own process, as a user starts it."""

    def __init__(self, shot: Path):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "fauna_usd", "edit", str(shot), "--no-browser"],
            stdout=subprocess.PIPE,
            text=True,
        )
        lines = []
        for line in self.proc.stdout:
            lines.append(line)
            if "?token=" in line:
                self.url = line.strip()
                break
        else:
            raise AssertionError(f"fauna-usd edit did not print its URL: {lines}")
        assert self.url.startswith("http://127.0.0.1:")

    def stop(self):
        self.proc.terminate()
        self.proc.wait(20)


@pytest.fixture
def served(tmp_path):
    shot = copy_sample(tmp_path)
    srv = _Served(shot)
    yield shot, srv
    srv.stop()


@pytest.fixture
def page(browser, served):
    shot, srv = served
    # bypass_csp: Playwright evaluates its own scripts; the page's CSP forbids eval.
    ctx = browser.new_context(viewport={"width": 1280, "height": 1000}, bypass_csp=True)
    pg = ctx.new_page()
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(srv.url + "&occlusion=analytic")
    pg.wait_for_function("window.editor && window.editor.ready", timeout=30000)
    yield pg, shot, srv
    ctx.close()
    assert not errors, errors


def _wait(cond, what: str, timeout: float = 20.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = cond()
        if v:
            return v
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _client(pg, x, y):
    return pg.evaluate(f"editor.toClient({x}, {y})")


def _frame(pg, f):
    pg.evaluate(f"editor.setFrame({f})")
    pg.wait_for_function(f"editor.plateDrawn === {f} && editor.data.frame === {f}")


def _canvas_stats(pg):
    return pg.evaluate("""(() => {
        const c = document.getElementById('view');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let sum = 0, n = 0, hash = 0;
        for (let i = 0; i < d.length; i += 4 * 97) { sum += d[i] + d[i + 1] + d[i + 2]; n++;
            hash = (hash * 31 + d[i] + 7 * d[i + 1] + 13 * d[i + 2]) % 1000000007; }
        return [sum / n / 3, hash, c.width, c.height];
    })()""")


def test_the_page_loads_and_draws_the_plate(page):
    pg, shot, srv = page
    assert pg.evaluate("editor.plateDrawn") == 1
    mean, _, w, h = _canvas_stats(pg)
    assert (w, h) == (960, 720)  # the 320x240 plate, shown 3x
    assert mean > 20  # the plate is drawn, not a black canvas
    assert pg.locator("#shot-name").inner_text() == "shot"
    assert "frames 1..32" in pg.locator("#status").inner_text()
    _frame(pg, 9)
    out = pg.screenshot()
    assert len(out) > 10000
    if os.environ.get("FAUNA_UPDATE_SCREENSHOT"):
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        SCREENSHOT.write_bytes(out)


def test_scrubbing_changes_the_frame(page):
    pg, shot, srv = page
    before = _canvas_stats(pg)
    pg.locator("#scrub").fill("12")
    pg.wait_for_function("editor.plateDrawn === 12 && editor.data.frame === 12")
    assert pg.locator("#frame").input_value() == "12"
    assert pg.locator("#view").get_attribute("data-frame") == "12"
    assert _canvas_stats(pg)[1] != before[1]
    pg.locator("#view").click(position={"x": 5, "y": 5})  # focus the page, not an input
    pg.keyboard.press("ArrowRight")
    pg.wait_for_function("editor.data.frame === 13")
    assert pg.locator("#scrub").input_value() == "13"


def test_clicking_adds_snake_points_that_land_in_the_stage(page):
    pg, shot, srv = page
    _frame(pg, 5)
    pg.locator("#mode-snake").click()
    clicks = [(60.0, 50.0), (80.0, 56.0), (100.0, 60.0)]
    for k, (x, y) in enumerate(clicks):
        pg.mouse.click(*_client(pg, x, y))
        if k:  # from the second click on, the snake is on the stage
            _wait(
                lambda k=k: (
                    "snake1" in _snake_names(shot) and len(user_points(shot, "snake1").get(5, [])) == k + 1
                ),
                f"point {k + 1} of snake1",
            )
    pts = user_points(shot, "snake1")
    assert sorted(pts) == [5]
    np.testing.assert_allclose(pts[5], clicks, atol=0.5)
    pg.keyboard.press("Enter")
    pg.wait_for_function("editor.mode === 'pose'")
    # the page shows it, as a user-placed snake (once it has read the frame again)
    pg.wait_for_function(
        "editor.data.snakes.some(s => s.name === 'snake1' && s.kind === 'user')", timeout=10000
    )
    # Dragging the line between two points moves the whole snake.
    _drag(pg, (70.0, 53.0), (73.0, 55.0), steps=3)
    _wait(
        lambda: np.allclose(user_points(shot, "snake1")[5], np.add(clicks, [3.0, 2.0]), atol=0.5),
        "the whole snake moved",
    )


def _snake_names(shot):
    from fauna_usd.stage import snakes as S

    sh = fresh_shot(shot)  # keep the stage alive while its prims are read
    return [p.GetName() for p in S.snake_prims(sh.stage)]


def _drag(pg, a, b, steps=8):
    pg.mouse.move(*_client(pg, *a))
    pg.mouse.down()
    for t in np.linspace(0, 1, steps + 1)[1:]:
        p = np.asarray(a) + t * (np.asarray(b) - np.asarray(a))
        pg.mouse.move(*_client(pg, *p))
        time.sleep(0.03)
    pg.mouse.up()


def test_dragging_a_segment_end_then_key_writes_a_key(page):
    pg, shot, srv = page
    _frame(pg, 5)
    seg = "right_forearm"
    segs = pg.evaluate("editor.info.segments.map(s => s.name)")
    k = segs.index(seg)
    joint, end = (
        np.array(v) for v in pg.evaluate(f"[editor.data.segments[{k}].joint, editor.data.segments[{k}].end]")
    )
    # Turn the segment by 40 degrees about its joint (screen: clockwise).
    d = end - joint
    c, s = np.cos(np.radians(40)), np.sin(np.radians(40))
    target = joint + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
    path = str(fresh_shot(shot).segment_paths[k])
    before = key_frames(shot, "setup", path)
    _drag(pg, end, target)
    pg.wait_for_function("editor.data.source === 'draft'")

    def turned():  # the page shows each drag step's answer; the last one is the release point's
        e = np.array(pg.evaluate(f"editor.data.segments[{k}].end"))
        got = np.degrees(np.arctan2(*(e - joint)[::-1]) - np.arctan2(*d[::-1]))
        return [e] if abs((got + 180) % 360 - 180 - 40) < 1.0 else None

    (new_end,) = _wait(turned, "the segment turned by 40 degrees", timeout=10.0)
    assert key_frames(shot, "setup", path) == before  # a draft until keyed
    pg.locator("#key").click()
    _wait(lambda: 5 in key_frames(shot, "setup", path), "the key at frame 5 in setup.usda")
    pg.wait_for_function("editor.data.source === 'keys'")
    keyed_end = np.array(pg.evaluate(f"editor.data.segments[{k}].end"))
    np.testing.assert_allclose(keyed_end, new_end, atol=0.05)
    assert 5 in pg.evaluate("editor.info.timeline.keys")
    # Undo takes the key away again.
    pg.locator("#undo").click()
    _wait(lambda: 5 not in key_frames(shot, "setup", path), "the key undone")


def test_dragging_a_snake_point_writes_a_user_point_and_undo_restores_it(page):
    pg, shot, srv = page
    _frame(pg, 9)
    before = user_points(shot, "tail1")[9]
    a = before[2]
    b = a + np.array([6.0, -4.0])
    _drag(pg, a, b, steps=4)
    _wait(lambda: np.allclose(user_points(shot, "tail1")[9][2], b, atol=0.5), "the moved user point")
    np.testing.assert_array_equal(user_points(shot, "tail1")[9][[0, 1, 3, 4]], before[[0, 1, 3, 4]])
    pg.locator("#undo").click()
    _wait(lambda: np.array_equal(user_points(shot, "tail1")[9], before), "the point restored")
    pg.locator("#redo").click()
    _wait(lambda: np.allclose(user_points(shot, "tail1")[9][2], b, atol=0.5), "the point redone")


def test_track_from_the_page_shows_progress_and_results(page):
    from fauna_usd.stage.filter_io import solved_frames

    pg, shot, srv = page
    pg.locator("#track-first").fill("1")
    pg.locator("#track-last").fill("3")
    pg.locator("#track").click()
    pg.wait_for_function(
        "document.getElementById('status').textContent.startsWith('track done')", timeout=90000
    )
    assert solved_frames(fresh_shot(shot)) == [1, 2, 3]
    assert pg.evaluate("editor.track.done") == 3 and pg.evaluate("editor.track.total") == 3
    assert pg.locator("#track-progress").get_attribute("max") == "3"
    assert pg.evaluate("editor.info.timeline.solved") == [1, 2, 3]
    _frame(pg, 2)
    assert pg.evaluate("editor.data.source").startswith("solve")


def test_the_page_says_who_holds_the_lock(page):
    pg, shot, srv = page
    _frame(pg, 9)
    before = user_points(shot, "tail1")[9]
    with lock_holder(shot) as holder:
        _drag(pg, before[1], before[1] + [5.0, 5.0], steps=3)
        pg.wait_for_function("document.getElementById('status').className === 'error'")
        msg = pg.locator("#status").inner_text()
        assert "being written by `fauna-usd track`" in msg and f"pid {holder.pid}" in msg
        np.testing.assert_array_equal(user_points(shot, "tail1")[9], before)
        # the page shows the stage as it is: the point goes back
        pg.wait_for_function(
            f"Math.abs(editor.data.snakes.find(s => s.name === 'tail1').points[1][0] - {before[1][0]}) < 1e-3"
        )


# --- out of the plate, proportions, layers, re-anchoring ----------------------------------
def _seg(pg, name):
    k = pg.evaluate(f"editor.info.segments.findIndex(s => s.name === {name!r})")
    s = pg.evaluate(f"editor.data.segments[{k}]")
    return k, np.array(s["joint"]), np.array(s["end"]), s["tilt"]


def test_shift_drag_tilts_a_segment_out_of_the_plate_flip_and_key(page):
    from fauna_usd.kinematics import forward_kinematics
    from fauna_usd.stage import keys as K

    pg, shot, srv = page
    _frame(pg, 5)
    seg = "right_forearm"
    k, joint, end, tilt0 = _seg(pg, seg)
    target = joint + 0.5 * (end - joint)
    pg.keyboard.down("Shift")
    _drag(pg, end, target)
    pg.keyboard.up("Shift")

    def tilted():
        _, _, e, t = _seg(pg, seg)
        return (e, t) if np.allclose(e, target, atol=0.5) and abs(t) > 45 else None

    e1, tilt1 = _wait(tilted, "the end on the pointer, tilted out of the plate")
    assert np.sign(tilt1) == np.sign(tilt0) and pg.evaluate("editor.data.source") == "draft"
    side = "toward the viewer" if tilt1 > 0 else "away from the viewer"
    pg.wait_for_function(f"document.getElementById('status').textContent.endsWith({side!r})")
    pg.locator("#flip").click()
    pg.wait_for_function(f"editor.data.segments[{k}].tilt * {tilt1} < 0")
    _, _, e2, tilt2 = _seg(pg, seg)
    np.testing.assert_allclose(e2, e1, atol=0.05)
    assert abs(tilt2 + tilt1) < 0.01 and "flipped" in pg.locator("#status").inner_text()
    path = str(fresh_shot(shot).segment_paths[k])
    pg.locator("#key").click()
    _wait(lambda: 5 in key_frames(shot, "setup", path), "the key at frame 5 in setup.usda")
    sh = fresh_shot(shot)
    h = sh.model.hierarchy
    t, rots, _ = K.current_pose(sh, 5)
    wr, wp = forward_kinematics(h, rots, t)
    axis = wr[k] @ h.axes[k]
    assert abs(np.degrees(np.arcsin(axis[2])) - tilt2) < 0.01  # the keyed side is the flipped one
    np.testing.assert_allclose(sh.plane.world_to_pixels(wp[k] + axis * h.lengths[k]), e2, atol=0.05)
    pg.locator("#undo").click()
    _wait(lambda: 5 not in key_frames(shot, "setup", path), "the key undone")


def test_scale_a_segment_from_the_page(page):
    from fauna_usd.stage.model_io import segment_prims
    from fauna_usd.stage.proportions_io import read_scales

    def scales():
        sh = fresh_shot(shot)
        return np.stack(read_scales(segment_prims(sh.model_prim)))

    pg, shot, srv = page
    _frame(pg, 5)
    seg = "left_upper_leg"
    k, joint, end, _ = _seg(pg, seg)
    pg.mouse.click(*_client(pg, *end))  # picks the segment (no drag: the pose stays)
    assert pg.locator("#scale-segment").inner_text() == seg
    assert pg.locator("#scale-length").input_value() == "1"
    pg.locator("#scale-length").fill("1.5")
    pg.locator("#scale-width").fill("0.8")
    pg.locator("#scale").click()
    _wait(lambda: scales()[0, k] == 1.5, "fauna:lengthScale 1.5 in setup.usda")
    assert scales()[1, k] == pytest.approx(0.8) and np.sum(scales() != 1) == 2
    pg.wait_for_function(f"editor.info.segments[{k}].length_scale === 1.5")
    _wait(  # the page draws the scaled segment
        lambda: np.allclose(_seg(pg, seg)[2] - _seg(pg, seg)[1], 1.5 * (end - joint), atol=0.05),
        "the segment drawn 1.5 times longer",
    )
    pg.wait_for_function("document.getElementById('status').textContent.includes('anchors at frames 1, 17')")
    pg.locator("#undo").click()
    _wait(lambda: np.all(scales() == 1.0), "the scales undone")
    pg.wait_for_function(f"editor.info.segments[{k}].length_scale === 1")
    _wait(lambda: np.allclose(_seg(pg, seg)[2], end, atol=0.02), "the segment's end back where it was")
    assert pg.locator("#scale-length").input_value() == "1"


def _near_colour(img, xy, colour, radius=2, tol=40):
    """Whether a pixel within ``radius`` of canvas pixel ``xy`` has ``colour`` (RGB) within ``tol``."""
    x, y = (int(round(v)) for v in xy)
    patch = img[y - radius : y + radius + 1, x - radius : x + radius + 1].astype(int)
    return bool(np.any(np.all(np.abs(patch - np.asarray(colour)) <= tol, axis=-1)))


def _canvas_png(pg):
    import cv2

    data = pg.locator("#view").screenshot()
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def test_lost_hidden_and_residual_layers_are_drawn_and_toggle(page):
    from editor_helpers import tracked_tail

    pg, shot, srv = page
    pts, visible, lost = tracked_tail(shot, 10)  # written after the server started: it reads it again
    _frame(pg, 10)
    pg.wait_for_function("editor.data.snakes.some(s => s.name === 'tail1' && s.kind === 'tracked')")
    scale = pg.evaluate("editor.scale")
    hexes = pg.evaluate("window.EDITOR_COLORS")
    rgb = {k: tuple(int(v[i : i + 2], 16) for i in (1, 3, 5)) for k, v in hexes.items()}
    res = next(a for a in pg.evaluate("editor.data.anchors") if a["snake"] == "tail1")["residuals"]
    a, p = max(res, key=lambda r: np.hypot(*np.subtract(r[0], r[1])))
    assert np.hypot(*np.subtract(a, p)) * scale > 12  # long enough that its middle is clear of marks
    where = {
        "lost": pts[1] * scale,
        "hidden": pts[3] * scale,
        "residual": (np.add(a, p) / 2) * scale,
    }
    img = _canvas_png(pg)
    for layer, xy in where.items():
        assert _near_colour(img, xy, rgb[layer]), f"{layer} not drawn at {xy}"
    assert not _near_colour(img, pts[1] * scale, rgb["hidden"])  # lost and hidden differ
    assert not _near_colour(img, pts[3] * scale, rgb["lost"])
    for layer, xy in where.items():
        pg.locator(f"#show-{layer}s" if layer == "residual" else f"#show-{layer}").uncheck()
        off = _canvas_png(pg)
        assert not _near_colour(off, xy, rgb[layer]), f"{layer} still drawn with its layer off"
        others = [m for m in where if m != layer]
        for m in others:  # the other layers stay
            assert _near_colour(off, where[m], rgb[m]), f"{m} gone with {layer} off"
        pg.locator(f"#show-{layer}s" if layer == "residual" else f"#show-{layer}").check()


def test_anchor_after_posing_in_the_page_anchors_to_the_draft(page):
    from fauna_usd.stage.anchors import read_anchor_frames

    pg, shot, srv = page
    _frame(pg, 9)
    seg = "left_forearm"
    k, joint, end, _ = _seg(pg, seg)
    pg.locator("#show-snakes").uncheck()  # so the end, not a snake point, takes the drag
    d = end - joint
    c, s = np.cos(np.radians(35)), np.sin(np.radians(35))
    _drag(pg, end, joint + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]]))
    pg.wait_for_function("editor.data.source === 'draft'")
    pg.locator("#show-snakes").check()
    pg.locator("#snake").select_option(seg)
    pg.locator("#anchor").click()

    def anchored():
        sh = fresh_shot(shot)
        idx = {n: i for i, n in enumerate(sh.model.hierarchy.names)}
        return 9 in read_anchor_frames(sh.stage, seg, idx)

    _wait(anchored, "anchors of left_forearm at frame 9")
    pg.wait_for_function(f"editor.data.anchors.some(a => a.snake === {seg!r} && a.frame === 9)")
    assert pg.evaluate("editor.data.source") == "draft"  # the draft stays until keyed
    a = pg.evaluate(f"editor.data.anchors.find(a => a.snake === {seg!r}).anchors")
    pts = pg.evaluate(f"editor.data.snakes.find(s => s.name === {seg!r}).points")
    np.testing.assert_allclose(a, pts, atol=0.01)  # anchored where the posed model is
