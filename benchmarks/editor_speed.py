"""Speed of the editor page (``fauna-usd edit``) on a 1920x1080 shot, in Debian's chromium.

    python benchmarks/editor_speed.py [--frames 24] [--out benchmarks/EDITOR_SPEED.md]

Makes a 1920x1080 PNG shot (the built-in human, one key), serves it with
``fauna-usd edit --no-browser`` (its own process, as a user starts it) and drives the
page with Playwright: page load (navigation to the first plate drawn), one drag
round trip (a ``/api/pose/turn`` request and its answer, median of 15), the same for
a shift-drag out of the plate (``/api/pose/tilt``), and frames
per second when scrubbing every frame in turn (each step waits for the frame's
JSON and plate and the redraw), a first pass and a second one (the browser's image
cache warm; the server makes the proxies in the background from its start, so
the first pass mostly finds them made), and the time to make one proxy (decode
the 1920x1080 PNG, reduce to 960x540, encode JPEG). Prints a Markdown table and
writes it to --out.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHROMIUM = next(
    (p for p in ("/usr/bin/chromium", "/usr/lib/chromium/chromium") if os.access(p, os.X_OK)), None
)
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def make_shot(folder: Path, frames: int) -> Path:
    import cv2

    from fauna_usd.ingest import ingest

    plates = folder / "plates"
    plates.mkdir(parents=True)
    yy, xx = np.mgrid[0:1080, 0:1920]
    base = np.stack([xx * 255 // 1920, yy * 255 // 1080, (xx + yy) * 255 // 3000], -1).astype(np.uint8)
    for k in range(frames):
        img = base.copy()
        cv2.circle(img, (600 + 20 * k, 540), 180, (40, 160, 230), -1)
        cv2.rectangle(img, (1200, 300 + 10 * k), (1500, 700 + 10 * k), (230, 90, 60), -1)
        cv2.imwrite(str(plates / f"f.{k + 1:04d}.png"), img)
    shot = folder / "sh"
    ingest(plates / "f.####.png", shot, model="human", fps=24)
    subprocess.run(
        [sys.executable, "-m", "fauna_usd", "key", str(shot), "--frame", "1"], check=True, capture_output=True
    )
    return shot


def measure(shot: Path, frames: int) -> dict:
    from playwright.sync_api import sync_playwright

    proc = subprocess.Popen(
        [sys.executable, "-m", "fauna_usd", "edit", str(shot), "--no-browser"],
        stdout=subprocess.PIPE,
        text=True,
    )
    url = next(line.strip() for line in proc.stdout if "?token=" in line)
    out = {}
    try:
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
            pg = b.new_context(viewport={"width": 1280, "height": 1000}, bypass_csp=True).new_page()
            t0 = time.perf_counter()
            pg.goto(url)
            pg.wait_for_function(
                "window.editor && window.editor.ready && editor.plateDrawn === 1", timeout=60000
            )
            out["page load (s)"] = time.perf_counter() - t0
            k = pg.evaluate("editor.info.segments.findIndex(s => s.name === 'upperArmL')")
            for route, label, shrink in (
                ("turn", "drag round trip (ms, median of 15)", 1.0),
                ("tilt", "shift-drag (out of the plate) round trip (ms, median of 15)", 0.6),
            ):
                trips = []
                joint, end = pg.evaluate(f"[editor.data.segments[{k}].joint, editor.data.segments[{k}].end]")
                for i in range(15):
                    trips.append(
                        pg.evaluate(f"""(async () => {{
                        const j = {joint}, a = {0.05 * (i + 1)}, m = {shrink};
                        const d = [{end[0] - joint[0]}, {end[1] - joint[1]}];
                        const to = [j[0] + m * (Math.cos(a) * d[0] - Math.sin(a) * d[1]),
                                    j[1] + m * (Math.sin(a) * d[0] + Math.cos(a) * d[1])];
                        const t0 = performance.now();
                        const r = await fetch('/api/pose/{route}', {{method: 'POST',
                            headers: {{'X-Fauna-Token': new URLSearchParams(location.search).get('token'),
                                      'Content-Type': 'application/json'}},
                            body: JSON.stringify({{frame: editor.frame, segment: 'upperArmL', to}})}});
                        editor.data = await r.json();
                        return performance.now() - t0;
                    }})()""")
                    )
                out[label] = statistics.median(trips)
                pg.evaluate(
                    "fetch('/api/pose/reset', {method: 'POST', headers: {'X-Fauna-Token': "
                    "new URLSearchParams(location.search).get('token'), 'Content-Type': "
                    "'application/json'}, body: JSON.stringify({frame: editor.frame})})"
                )
            for label in ("scrub, first pass (fps)", "scrub, second pass (fps)"):
                t0 = time.perf_counter()
                pg.evaluate(f"""(async () => {{
                    for (let f = 1; f <= {frames}; f++) await editor.setFrame(f);
                }})()""")
                out[label] = frames / (time.perf_counter() - t0)
                pg.evaluate("editor.setFrame(1)")
            b.close()
    finally:
        proc.terminate()
        proc.wait(20)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--out", default=str(Path(__file__).with_name("EDITOR_SPEED.md")))
    a = ap.parse_args(argv)
    if CHROMIUM is None:
        print("chromium is not installed (apt-get install chromium)", file=sys.stderr)
        return 1
    import fauna_usd.stage  # noqa: F401  (the schema before any stage)
    from fauna_usd.editor.proxies import make_proxy
    from fauna_usd.stage.shot import Shot

    load = os.getloadavg()[0]  # the machine is shared: say how busy it was
    with tempfile.TemporaryDirectory() as tmp:
        shot = make_shot(Path(tmp), a.frames)
        res = measure(shot, a.frames)
        sh = Shot.open(shot)
        times = []
        for f in range(1, 6):
            t0 = time.perf_counter()
            make_proxy(
                f, sh.frame_path(f), Path(tmp) / f"p{f}.jpg", sh.read_frame, plate_width=sh.plane.width
            )
            times.append(1000 * (time.perf_counter() - t0))
        res["one proxy, 1920x1080 PNG (ms, median of 5)"] = statistics.median(times)
    cpu = platform.processor() or platform.machine()
    lines = [
        f"# Editor speed\n\nWritten by `python benchmarks/editor_speed.py` on "
        f"{time.strftime('%Y-%m-%d')}; {os.cpu_count()} cores ({cpu}), Python "
        f"{platform.python_version()}, Debian chromium headless; a 1920x1080 PNG shot of "
        f"{a.frames} frames (built-in human), proxies 960x540 JPEG; load average {load:.1f} "
        "at the start (other sessions' work on the same cores).\n",
        "| measure | value |",
        "|---|---|",
    ]
    lines += [f"| {k} | {v:.2f} |" for k, v in res.items()]
    text = "\n".join(lines) + "\n"
    Path(a.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
