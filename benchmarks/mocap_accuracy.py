#!/usr/bin/env python3
"""Accuracy of the default track on synthetic shots of CMU motion capture, and on the samples.

Usage::

    python benchmarks/mocap_accuracy.py [--data DIR] [--work DIR] [--takes 01_01,05_02]
                                        [--motion FILE ...] [--no-samples] [--track-args "--one-way"]

For each CMU take (``01_01.bvh``, ``05_02.amc`` with ``05.asf``, ``131_01.bvh`` under
``--data``, default ``/work/shared/data/mocap/cmu``): ``fauna-usd synth`` renders 150 frames
at 30 fps (every 4th frame of the 120 fps capture), a key pose every 30 frames, auto snakes,
all other options at their defaults; ``fauna-usd track`` (default options, plus
``--track-args``) tracks it and ``fauna-usd eval`` measures it against the truth, all as
subprocesses, as a user would run them. Printed per take: the track's and the keys' (key
interpolation alone, the baseline, measured in the same run) mean 3D joint position error
(mm) and joint angle error (degrees), the track/keys ratios, and the track's frames per
second (wall clock of the whole ``track`` verb, noisy on a shared machine).

Also printed per take: ``depth``, the keys' mean error of the root's depth (world Z, mm).
The orthographic plate does not show depth, so the track keeps the keys' root depth and
this is a floor under its 3D position error (see the report of issue 15).

``--motion FILE`` (repeatable) adds motions the benchmark's takes are not, to check that a
change generalises (``../shared/data/mocap``'s ``parser-tests/test_mocapbank.bvh``,
``parser-tests/test_freebvh.bvh``, ``deepmimic/motions/humanoid3d_dance_a.txt`` were the
held-out check of the key prior's variants, ``docs/design_notes/solve.md``): each is rendered
at its own frame rate (every frame), 150 frames or to its end, a key every 30 frames, auto
snakes, and measured the same way.

Then the same for the three ``sample_stages`` (:data:`samples_accuracy.SAMPLES`, tracked in
copies the same way; ``benchmarks/samples_accuracy.py`` has the other variants) unless
``--no-samples``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

#: take -> synth arguments for its motion (relative to the data folder).
TAKES = {
    "01_01": ["--motion", "01_01.bvh"],
    "05_02": ["--motion", "05_02.amc", "--skeleton", "05.asf"],
    "131_01": ["--motion", "131_01.bvh"],
}
#: 150 frames at 30 fps (every 4th frame of 120 fps), a key every 30 frames, auto snakes.
SYNTH = ["--count", "150", "--step", "4", "--keys-every", "30", "--snakes", "auto"]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    return env


def _fauna(*args, cwd=None) -> str:
    out = subprocess.run(
        [sys.executable, "-m", "fauna_usd", *map(str, args)],
        env=_env(),
        capture_output=True,
        text=True,
        cwd=cwd,
    )
    if out.returncode:
        raise RuntimeError(f"fauna-usd {' '.join(map(str, args))} failed:\n{out.stderr}")
    return out.stdout


def synth_take(take: str, data: Path, out: Path) -> Path:
    """The take's synthetic shot in ``out`` (made once; reused when it is there)."""
    if (out / "shot.usda").exists() and (out / "truth.usda").exists():
        return out
    args = list(TAKES[take])
    for i, a in enumerate(args):
        if a in ("--motion", "--skeleton"):
            args[i + 1] = str(data / args[i + 1])
    _fauna("synth", *args, *SYNTH, "--out", out, "--force")
    return out


def synth_motion(motion: Path, out: Path) -> Path:
    """A ``--motion`` file's synthetic shot in ``out`` (made once): every frame of the motion,
    at most 150, a key every 30 frames, auto snakes."""
    if (out / "shot.usda").exists() and (out / "truth.usda").exists():
        return out
    from fauna_usd.mocap import load_motion

    count = min(150, load_motion(motion).n_frames)
    _fauna(
        "synth",
        "--motion",
        motion,
        "--count",
        count,
        "--keys-every",
        "30",
        "--snakes",
        "auto",
        "--out",
        out,
        "--force",
    )
    return out


def root_depth_error_mm(shot_dir: Path) -> float:
    """Mean |root Z error| of key interpolation against the truth, mm (unobservable depth)."""
    import numpy as np
    from pxr import Usd, UsdGeom

    from fauna_usd.evaluate import world_frames
    from fauna_usd.kinematics import interpolate_pose
    from fauna_usd.stage.keys import read_key_poses
    from fauna_usd.stage.model_io import find_model_prim, read_model, read_poses
    from fauna_usd.stage.shot import Shot

    shot = Shot.open(shot_dir)
    truth = Usd.Stage.Open(str(shot_dir / "truth.usda"))
    tmodel, tpaths = read_model(find_model_prim(truth))
    frames = list(shot.frames)
    h = shot.model.hierarchy
    _, twp = world_frames(tmodel, *read_poses(truth, tpaths, frames))
    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    kt, kr = interpolate_pose(h, rk, (tk[0], tk[1] - h.rest_offsets[0]), frames)
    _, kwp = world_frames(shot.model, kt + h.rest_offsets[0], kr)
    mpu = float(UsdGeom.GetStageMetersPerUnit(shot.stage))
    return float(np.abs(kwp[:, 0, 2] - twp[:, 0, 2]).mean() * mpu * 1000.0)


def measure(name: str, shot: Path, work: Path, track_args: list, depth: bool = True) -> dict:
    """Track a copy of ``shot`` and evaluate it: figures of the track and of the keys."""
    run_dir = work / f"track_{name}"
    shutil.rmtree(run_dir, ignore_errors=True)
    shutil.copytree(shot, run_dir)
    t0 = time.perf_counter()
    out = _fauna("track", run_dir, *track_args)
    wall = time.perf_counter() - t0
    m = re.search(r"tracked (\d+) frames in ([\d.]+) s \(([\d.]+) fps\)", out)
    fps = float(m.group(3)) if m else float("nan")
    report = run_dir / "eval.json"
    _fauna("eval", run_dir, "--truth", run_dir / "truth.usda", "--json", report)
    r = json.loads(report.read_text())
    res = {"track": r["track"]["overall"], "keys": r["keys"]["overall"], "fps": fps, "wall": wall}
    if depth:
        res["depth"] = root_depth_error_mm(run_dir)
    return res


def _line(name: str, r: dict) -> str:
    t, k = r["track"], r["keys"]
    depth = f"  depth floor {r['depth']:5.0f} mm" if "depth" in r else ""
    return (
        f"{name:10s} track {t['position_mm']:6.1f} mm {t['angle_deg']:5.1f} deg | "
        f"keys {k['position_mm']:6.1f} mm {k['angle_deg']:5.1f} deg | "
        f"ratio {t['position_mm'] / k['position_mm']:.2f} pos {t['angle_deg'] / k['angle_deg']:.2f}"
        f" ang | {r['fps']:5.1f} fps{depth}"
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=Path("/work/shared/data/mocap/cmu"))
    p.add_argument("--work", type=Path, help="keep the shots here (default: a temporary folder)")
    p.add_argument("--takes", default=",".join(TAKES), help="comma-separated takes ('' for none)")
    p.add_argument(
        "--motion",
        type=Path,
        action="append",
        default=[],
        help="one more motion file (repeatable): every frame, at most 150, a key every 30",
    )
    p.add_argument("--no-samples", action="store_true", help="skip the sample_stages")
    p.add_argument("--only-samples", action="store_true", help="skip the CMU takes")
    p.add_argument("--track-args", default="", help="extra arguments of fauna-usd track")
    a = p.parse_args(argv)
    track_args = shlex.split(a.track_args)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = a.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        print(
            f"fauna-usd track {' '.join(track_args) or '(defaults)'}; "
            "mean over joints and frames (fauna-usd eval)",
            flush=True,
        )
        if not a.only_samples:
            if not a.data.is_dir():
                print(f"no motion capture at {a.data}: takes skipped")
            else:
                for take in filter(None, a.takes.split(",")):
                    shot = synth_take(take, a.data, work / f"synth_{take}")
                    results[take] = measure(take, shot, work, track_args)
                    print(_line(take, results[take]), flush=True)
        for motion in a.motion:
            if not motion.is_file():
                raise SystemExit(f"--motion {motion}: no such file")
            name = motion.stem
            shot = synth_motion(motion, work / f"synth_{name}")
            results[name] = measure(name, shot, work, track_args)
            print(_line(name, results[name]), flush=True)
        if not a.no_samples:
            from samples_accuracy import SAMPLES

            for name in SAMPLES:
                results[name] = measure(name, ROOT / "sample_stages" / name, work, track_args, depth=False)
                print(_line(name, results[name]), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
