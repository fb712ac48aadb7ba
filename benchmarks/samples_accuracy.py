#!/usr/bin/env python3
"""Accuracy and speed of the tracker on the bundled samples; its section of BENCHMARKS.md.

Usage::

    python benchmarks/samples_accuracy.py [--out benchmarks/BENCHMARKS.md] [--only dancer] [--no-lsq]

For each sample of ``sample_stages/`` (tracked in temporary copies): the
tracks of :data:`VARIANTS` (the default options, the fast one-way track, a
least-squares solve, truth contours) against key-pose interpolation alone
(the baseline measured in the same run), as mean per-joint position error
(mm), angle error (degrees) and 2D joint error (pixels), plus frames per
second and milliseconds per stage. Prints the figures and writes them as
Markdown between the ``<!-- samples_accuracy -->`` markers of ``--out``
(added after its title when missing); the rest of the file is kept.

The "truth contours" track splits the error by cause: the same shot with
its snakes' user points set on the true silhouette edges in *every* frame
(the snakes re-placed from the truth pose exactly as the sample's own snake
frames were), so no contour is ever tracked. What that track
still gets wrong is what the anchored solve cannot observe or fit (twist,
out-of-plane turns, depth under the orthographic plate, hidden anchors);
the gap to the default track is what contour tracking costs.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ("dancer", "playground", "quadruped")
#: Function evaluations allowed to least_squares per frame (its default, 100 per parameter,
#: lets a frame run for minutes on a 31-segment model).
MAX_NFEV = 50


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def least_squares_solver(*args, **kwargs):
    """:func:`lsq.least_squares_solve` capped at :data:`MAX_NFEV` evaluations a frame."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from lsq import least_squares_solve

    return least_squares_solve(*args, max_nfev=MAX_NFEV, **kwargs)


def truth_contours(shot_dir: Path) -> None:
    """Author user points on the true silhouette edges at every frame (corrections.usda).

    The snakes are planned again at the sample's first anchor frame from the
    truth pose (:func:`fauna_usd.autosnakes.place_snakes`, the same plan the sample
    was made with: same pose, same segments, same switches) and their points
    placed from the truth pose in every frame; anchors are made again at the
    sample's own anchor frames. Everything else of the shot is unchanged.
    """
    from pxr import Usd

    from fauna_usd.autosnakes import place_snakes
    from fauna_usd.stage import snakes as S
    from fauna_usd.stage.anchors import read_anchor_frames
    from fauna_usd.stage.model_io import find_model_prim, read_model, read_poses
    from fauna_usd.stage.shot import Shot
    from fauna_usd.synth import fk_root

    shot = Shot.open(shot_dir)
    truth = Usd.Stage.Open(str(shot_dir / "truth.usda"))
    tmodel, tpaths = read_model(find_model_prim(truth))
    frames = list(shot.frames)
    root_x, rots = read_poses(truth, tpaths, frames)
    wr, wp = fk_root(tmodel, root_x, rots)
    h = shot.model.hierarchy
    index = {n: i for i, n in enumerate(h.names)}
    names, settings, anchor_frames = [], {}, set()
    for prim in S.snake_prims(shot.stage):
        snake = S.read_snake(prim)
        names.append(snake.segment or prim.GetName())
        settings[prim.GetName()] = {
            "translate": snake.translate,
            "in_plane": snake.in_plane,
            "out_of_plane": snake.out_of_plane,
        }
        anchor_frames |= set(read_anchor_frames(shot.stage, prim.GetName(), index))
    poses = {f: (wr[k], wp[k]) for k, f in enumerate(frames)}
    written = place_snakes(
        shot,
        "corrections",
        poses,
        anchor_frames=sorted(anchor_frames),
        segments=names,
        max_snakes=len(names),
        settings=settings,
    )
    if sorted(written) != sorted(names):
        raise RuntimeError(f"{shot_dir}: re-planned snakes {written} differ from the sample's {names}")
    shot.save("corrections")


#: The tracks measured per sample: label -> (run keyword arguments, description).
VARIANTS = {
    "track": ({}, "`fauna-usd track` with its default options (two-way, joint refinement, key prior)"),
    "one-way": ({"both_ways": False}, "`track --one-way`: the forward pass alone (the fast mode)"),
    "least squares": (
        {"solver": "lsq", "both_ways": False},
        "the one-way track with scipy.optimize.least_squares "
        "over the same residuals in place of the closed-form solve (at most "
        f"{MAX_NFEV} evaluations a frame, Jacobians by finite differences)",
    ),
    "truth contours": (
        {"oracle": True},
        "the default track with every snake's points on the "
        "true silhouette edges in every frame (no contour tracking)",
    ),
}


def replace_section(path: Path, name: str, body: str) -> None:
    """Write ``body`` between ``<!-- name -->`` and ``<!-- /name -->`` in ``path``, keeping the
    rest of the file; a missing section goes after the file's first line (its title)."""
    import re

    block = f"<!-- {name} -->\n{body.rstrip()}\n<!-- /{name} -->"
    text = path.read_text() if path.is_file() else "# Benchmarks\n"
    pattern = re.compile(rf"<!-- {name} -->.*?<!-- /{name} -->", flags=re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _m: block, text, count=1)
    else:
        first, _, rest = text.partition("\n")
        text = f"{first}\n\n{block}\n{rest}"
    path.write_text(text)


def run(name: str, tmp: Path, solver=None, oracle: bool = False, both_ways: bool = True) -> dict:
    from fauna_usd.stage.eval_io import evaluate_shot
    from fauna_usd.stage.shot import Shot
    from fauna_usd.track import TrackOptions, track

    if solver == "lsq":
        solver = least_squares_solver
    tag = (
        ("_lsq" if solver else "") + ("_truth_contours" if oracle else "") + ("" if both_ways else "_one_way")
    )
    shot_dir = tmp / (name + tag)
    shutil.copytree(ROOT / "sample_stages" / name, shot_dir)
    if oracle:
        truth_contours(shot_dir)
    t0 = time.perf_counter()
    summary = track(Shot.open(shot_dir), TrackOptions(solver=solver, both_ways=both_ways))
    wall = time.perf_counter() - t0
    report = evaluate_shot(shot_dir, shot_dir / "truth.usda")
    return {"summary": summary, "wall": wall, "report": report}


def _figures(o: dict) -> str:
    return f"{o['position_mm']:.0f} / {o['angle_deg']:.1f} / {o['pixels']:.1f}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "BENCHMARKS.md")
    p.add_argument("--only", choices=SAMPLES)
    p.add_argument("--no-lsq", action="store_true", help="leave out the least-squares track (minutes)")
    a = p.parse_args(argv)
    import fauna_usd.stage  # noqa: F401  (registers the schemas)

    names = [n for n in SAMPLES if not a.only or n == a.only]
    variants = {k: v for k, v in VARIANTS.items() if not (a.no_lsq and k == "least squares")}
    acc = {label: [] for label in list(variants) + ["key interpolation"]}
    fps = {label: [] for label in variants}
    solve_ms = {label: [] for label in variants}
    load = []
    stages, frames = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            for label, (kwargs, _) in variants.items():
                r = run(name, Path(tmp), **kwargs)
                load.append(os.getloadavg()[0])
                n = len(r["summary"].frames)
                acc[label].append(_figures(r["report"]["track"]["overall"]))
                fps[label].append(f"{n / r['wall']:.2f}")
                solve_ms[label].append(f"{1000 * r['summary'].timings.get('solve', 0.0) / max(n, 1):.1f}")
                print(
                    f"{name:10s} {label:15s} {acc[label][-1]}  {fps[label][-1]} frames/s, "
                    f"solve {solve_ms[label][-1]} ms/frame",
                    flush=True,
                )
                if label == "track":
                    frames.append(n)
                    acc["key interpolation"].append(_figures(r["report"]["keys"]["overall"]))
                    s = r["summary"]
                    total = sum(s.timings.values()) or 1.0
                    stages.append(
                        f"| {name} | "
                        + " | ".join(
                            f"{1000 * s.timings.get(k, 0.0) / n:.1f} "
                            f"({100 * s.timings.get(k, 0.0) / total:.0f}%)"
                            for k in (
                                "decode",
                                "prepare",
                                "propagate",
                                "occlusion",
                                "snap",
                                "solve",
                                "author",
                            )
                        )
                        + " |"
                    )
    head = "| | " + " | ".join(f"{n} ({f} frames)" for n, f in zip(names, frames)) + " |"
    rule = "|---|" + "---|" * len(names)
    text = "\n".join(
        [
            "## Accuracy on the samples",
            "",
            f"Written by `python benchmarks/samples_accuracy.py` on {time.strftime('%Y-%m-%d')}; "
            f"machine: {machine()}; offscreen GL through EGL (Mesa llvmpipe); 1-minute load "
            f"{min(load):.1f}-{max(load):.1f} during the tracks (frames per second are the wall "
            "clock's, so they fall with the load; the errors do not depend on it).",
            "",
            "Mean over joints and frames: 3D joint position (mm) / joint angle (degrees) / 2D joint "
            "position (pixels), against the sample's truth.usda (`fauna-usd eval`).",
            "",
            *[f"- **{label}**: {desc}" for label, (_, desc) in variants.items()],
            "- **key interpolation**: the key poses alone (the baseline)",
            "",
            "The truth-contours error is what the anchored solve cannot observe or fit (twist, "
            "out-of-plane turns, depth under the orthographic plate, hidden anchors); its gap to "
            "the default track is what contour tracking costs.",
            "",
            head,
            rule,
            *[f"| {label} | " + " | ".join(v) + " |" for label, v in acc.items()],
            "",
            "### Speed (frames per second, the whole track)",
            "",
            head,
            rule,
            *[f"| {label} | " + " | ".join(v) + " |" for label, v in fps.items()],
            "",
            "### Solve time (ms per frame; the two-way track solves most frames twice, the "
            "backward pass's on a second process when there is one)",
            "",
            head,
            rule,
            *[f"| {label} | " + " | ".join(v) + " |" for label, v in solve_ms.items()],
            "",
            "### Time per frame and stage of the default track (ms, share; both passes of the "
            "two-way track and both of its processes, per frame of the shot)",
            "",
            "| sample | decode | prepare | propagate | occlusion | snap | solve | author |",
            "|---|---|---|---|---|---|---|---|",
            *stages,
            "",
            "Per-frame solver comparisons on the solver's own problems: "
            "`benchmarks/solver_vs_least_squares.py`.",
        ]
    )
    replace_section(a.out, "samples_accuracy", text)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
