"""The real-footage check of issue 15: how well the tracked model covers the dancer.

``../shared/data/video/dancer.avi`` frames 1..90 ingested with the human
model; the rough key pose at frame 1 a user makes by eye (root on her
pelvis, both upper arms turned down 85 degrees: ``_footage.ingest_posed_dancer``,
the same as benchmarks/snake_auto_real.py). Then, per variant:

* ``keys``: nothing else; the key pose held (what the keys alone give);
* ``track``: ``snake auto --frame 1``, ``model --fit 1 --reanchor``, ``track``;
* ``track+matte``: first ``matte --key blue`` (the product's keyer:
  colour difference, Otsu's threshold), then the same; the matte adds to
  the snakes' edge energy, to the proportions fit (its outline) and to the
  solve's refinement (the silhouette term, ``track --silhouette-weight``,
  default 1);
* ``track+matte-edges``: the same without the silhouette term
  (``track --silhouette-weight 0``): the matte only in the edge energy and the fit.

Printed: at frame 1 and every 10th frame, the IoU of the projected model
(the analytic silhouette of its ellipsoids on the plate, with the shot's
proportions, at the solved pose or else the keys') with the blue-screen
truth key of data/README.md (``_footage.dancer_key``: HSV thresholds, a 5x5
opening, the largest component; a different method from the keyer the
tracker is given); the mean; and the keyer's own IoU with the truth. The
issue's target is 0.8 or more at every 10th frame.

Without the data the script says so and exits 0. Nothing here is tuned to
the clip: every parameter is the documented default.

    python benchmarks/dancer_iou.py [--data ../shared/data] [--variants keys,track,track+matte-edges,track+matte]
        [--baseline ../main]

``--baseline DIR`` also makes every variant with the ``fauna-usd`` of another
checkout (the same base shot, the same measure), printed as ``VARIANT@base``:
both rows of one run, under the same load.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from _footage import DEFAULT_DATA, cli_env, dancer_key, ingest_posed_dancer, iou, run, video_frames

FRAMES = 90
VARIANTS = ("keys", "track", "track+matte-edges", "track+matte")


def silhouettes(shot_dir: Path, frames: list) -> dict:
    """``{frame: bool (H, W)}``: the shot's model projected at its solved (else keyed) pose."""
    from fauna_usd.kinematics import forward_kinematics
    from fauna_usd.occlusion.analytic import analytic_segment_image
    from fauna_usd.stage.keys import key_pose, read_key_poses, solved_pose
    from fauna_usd.stage.shot import Shot

    shot = Shot.open(shot_dir)
    model, h = shot.model, shot.model.hierarchy
    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    layer = shot.layer("solve")
    out = {}
    for f in frames:
        pose = solved_pose(shot.stage, layer, shot.segment_paths, h, f) or key_pose(h, rk, tk, f)
        wr, wp = forward_kinematics(h, pose[1], pose[0])
        out[f] = analytic_segment_image(model, wr, wp, shot.plane) >= 0
    return out


def variant(name: str, base: Path, work: Path, env, cwd=None) -> tuple[Path, str]:
    """Make the variant's shot from the posed ``base``; (shot, a note of what the verbs said).

    ``cwd``: the checkout whose ``fauna-usd`` runs (``_footage.run``), None for this one.
    """
    shot = work / name.replace("+", "_")
    shutil.copytree(base, shot)
    if name == "keys":
        return shot, ""
    note = []
    if name.startswith("track+matte"):
        out = run(["matte", shot, "--key", "blue"], env, cwd)
        note.append(out.strip().splitlines()[0])
    note.append(run(["snake", "auto", shot, "--frame", 1], env, cwd).strip().splitlines()[-1])
    fit = run(["model", shot, "--fit", 1, "--reanchor"], env, cwd)
    edges = ["--silhouette-weight", 0] if name == "track+matte-edges" else []
    log = run(["track", shot, *edges], env, cwd)
    m = re.search(r"tracked (\d+) frames in ([0-9.]+) s", log)
    if m:
        note.append(f"track {1000 * float(m.group(2)) / int(m.group(1)):.0f} ms/frame")
    note.append(f"fit: {len(fit.splitlines())} lines")
    return shot, "; ".join(note)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="shared data folder")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated: {', '.join(VARIANTS)}")
    ap.add_argument("--keep", type=Path, help="copy the variants' shots into this folder")
    ap.add_argument("--baseline", type=Path, help="also run the variants with this checkout's fauna-usd")
    a = ap.parse_args(argv)
    video = a.data / "video" / "dancer.avi"
    if not video.exists():
        print(f"dancer_iou: no {video}: nothing measured")
        return 0
    names = [v for v in a.variants.split(",") if v]
    bad = [v for v in names if v not in VARIANTS]
    if bad:
        raise SystemExit(f"unknown variants {bad}; expected some of {VARIANTS}")
    env = cli_env()
    check = [1] + list(range(10, FRAMES + 1, 10))
    bgr = video_frames(video, 1, FRAMES)
    truth = {f: dancer_key(bgr[f - 1]) for f in check}
    rows = {}
    with tempfile.TemporaryDirectory(prefix="dancer_iou_") as tmp:
        base = Path(tmp) / "base"
        ingest_posed_dancer(video, base, FRAMES, env)
        runs = [(name, name, env, None) for name in names]
        if a.baseline:
            other = a.baseline.resolve()
            benv = dict(env, PYTHONPATH=str(other))
            runs += [(f"{name}@base", name, benv, other) for name in names if name != "keys"]
        for label, name, venv, cwd in runs:
            shot, note = variant(name, base, Path(tmp) / label.replace("@", "_"), venv, cwd)
            sil = silhouettes(shot, check)
            rows[label] = [iou(sil[f], truth[f]) for f in check]
            if name.startswith("track+matte"):
                from fauna_usd.mattes import read_matte

                keyed = [iou(read_matte(shot / "mattes" / f"matte.{f:04d}.png"), truth[f]) for f in check]
                note += f"; keyer IoU vs truth {np.mean(keyed):.3f} (min {min(keyed):.3f})"
            print(f"{label}: {note}" if note else label)
            if a.keep:
                shutil.copytree(shot, a.keep / label.replace("+", "_").replace("@", "_"), dirs_exist_ok=True)
    print("dancer frames 1..90: IoU of the projected model with the blue-screen truth key")
    print(f"  {'frame':18s}" + "".join(f"{f:>6d}" for f in check) + "   mean    min")
    for name, r in rows.items():
        print(f"  {name:18s}" + "".join(f"{v:6.2f}" for v in r) + f"  {np.mean(r):5.3f}  {min(r):5.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
