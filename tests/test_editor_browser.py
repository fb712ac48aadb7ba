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
