#!/usr/bin/env python3
"""Honest synthetic shots: keys against the default track when the body is not the model.

Usage::

    python benchmarks/synth_honest.py [--motion ../shared/data/mocap/cmu/01_01.bvh] [--frames 150] [--write]

A CMU take rendered by ``fauna-usd synth`` at 30 fps (every 4th frame of the
120 fps take), ``--frames`` frames, a key every 30 frames, auto snakes,
320x240, then the default ``fauna-usd track``, measured with ``fauna-usd eval``
(mean per-joint position error in mm, angle error in degrees) for the keys
alone and for the track. Rows:

* ``plain``: the body is the tracker's model, orthographic plate (as before);
* ``prop+persp``: ``--proportions 0.1 --perspective 35``: segment lengths and
  widths of the body differ from the model by up to 10 %, a 35 mm lens;
* ``prop+persp, fit``: the same shot after ``fauna-usd model --fit 1
  --reanchor`` (the proportions fitted at the first key frame from the
  snakes' user points there, the anchors remade with them);
* ``prop``, ``prop, fit``: proportions only (orthographic), without and with the fit.

Also the keys' position error on the key frames alone (true pose there: what
is left is the proportions and the lens).

Every shot is made and tracked in a temporary folder through the CLI, as a
user would; nothing is tuned to the take.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The shared data sit beside the repository (or its worktree's parent).
MOTION = (
    next(
        (p for p in (ROOT.parent / "shared", ROOT.parent.parent / "shared") if (p / "data").is_dir()),
        ROOT.parent / "shared",
    )
    / "data/mocap/cmu/01_01.bvh"
)
MARK = "synth_honest"
ROWS = (
    ("plain", [], False),
    ("prop", ["--proportions", "0.1"], False),
    ("prop, fit", ["--proportions", "0.1"], True),
    ("prop+persp", ["--proportions", "0.1", "--perspective", "35"], False),
    ("prop+persp, fit", ["--proportions", "0.1", "--perspective", "35"], True),
)


def cli(*args) -> str:
    proc = subprocess.run(
        [sys.executable, "-m", "fauna_usd", *map(str, args)], capture_output=True, text=True, cwd=ROOT
    )
    if proc.returncode != 0:
        raise SystemExit(f"fauna-usd {' '.join(map(str, args))} failed:\n{proc.stderr[-2000:]}")
    return proc.stdout


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--motion", default=str(MOTION))
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--only", help="run only the row with this label")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "BENCHMARKS.md")
    p.add_argument("--write", action="store_true", help="put the table into --out (its own marked section)")
    a = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, synth_args, fit in ROWS:
            if a.only and label != a.only:
                continue
            shot = Path(tmp) / f"shot{len(rows)}"
            cli(
                "synth",
                "--motion",
                a.motion,
                "--out",
                shot,
                "--count",
                a.frames,
                "--step",
                4,
                "--keys-every",
                30,
                "--size",
                "320x240",
                *synth_args,
            )
            fit_text = ""
            if fit:
                out = cli("model", shot, "--fit", 1, "--reanchor")
                fit_text = next(x for x in out.splitlines() if x.startswith("outline residual"))
            t0 = time.perf_counter()
            cli("track", shot)
            secs = time.perf_counter() - t0
            cli("eval", shot, "--truth", shot / "truth.usda", "--json", shot / "eval.json")
            rep = json.loads((shot / "eval.json").read_text())
            row = {"label": label, "fps": a.frames / secs, "fit": fit_text}
            for part in ("keys", "track"):
                row[part] = (rep[part]["overall"]["position_mm"], rep[part]["overall"]["angle_deg"])
            keyed = [k for k, f in enumerate(rep["keys"]["frames"]) if (f - 1) % 30 == 0]
            row["at_keys"] = sum(rep["keys"]["per_frame"]["position_mm"][k] for k in keyed) / len(keyed)
            rows.append(row)
            print(
                f"{label:<16} keys {row['keys'][0]:6.1f} mm {row['keys'][1]:5.1f} deg   "
                f"track {row['track'][0]:6.1f} mm {row['track'][1]:5.1f} deg   "
                f"(x{row['track'][0] / row['keys'][0]:.2f})  keys at key frames "
                f"{row['at_keys']:.1f} mm  {row['fps']:.1f} fps  {fit_text}",
                flush=True,
            )
    lines = [
        f"<!-- {MARK} -->",
        "## Honest synthetic shots (body not the model, perspective lens)",
        "",
        f"Written by `python benchmarks/synth_honest.py` on {time.strftime('%Y-%m-%d')}: "
        f"{Path(a.motion).name}, {a.frames} frames at 30 fps, a key every 30 frames, auto "
        "snakes, default track, `fauna-usd eval` (mean per-joint position mm / angle deg). "
        "prop: `synth --proportions 0.1`; persp: `--perspective 35`; fit: `fauna-usd model "
        "--fit 1 --reanchor` before the track.",
        "",
        '"at key frames": the keys\' position error on the key frames alone, where the '
        "pose is true and only the proportions (and the lens) are wrong.",
        "",
        "| shot | keys mm | keys deg | track mm | track deg | track / keys (mm) | keys mm at key frames |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['keys'][0]:.1f} | {r['keys'][1]:.1f} | "
            f"{r['track'][0]:.1f} | {r['track'][1]:.1f} | "
            f"{r['track'][0] / r['keys'][0]:.2f} | {r['at_keys']:.1f} |"
        )
    lines.append(f"<!-- /{MARK} -->")
    block = "\n".join(lines)
    print("\n" + block)
    if a.write and not a.only:
        import re

        text = a.out.read_text() if a.out.is_file() else ""
        pat = re.compile(rf"<!-- {MARK} -->.*?<!-- /{MARK} -->", flags=re.S)
        text = pat.sub(lambda _: block, text) if pat.search(text) else text.rstrip("\n") + "\n\n" + block
        a.out.write_text(text.rstrip("\n") + "\n")
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
