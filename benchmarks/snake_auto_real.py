"""`snake auto` and side-aware snapping on real footage (issue 14, items 2 and 5).

Two measurements, each today's way ("old") against the new one:

* ``dancer``: ``../shared/data/video/dancer.avi`` frames 1..90 ingested with
  the human model; one rough key pose at frame 1, made by eye the way a user
  would (the root moved onto her pelvis, both upper arms turned down 85
  degrees from the T-pose; no other segment keyed and nothing adjusted to a
  score). Then ``snake auto --frame 1`` and ``snake snap --all --frame 1``:
  old = ``snake auto --on-model`` + ``snap --side-weight 0`` (points on the
  model's outline, the paper's snap); new = ``snake auto`` (edge search in
  the band, side-aware snap) + ``snap``; new-0 = placed the new way, tracked
  with ``fauna:weight:side`` 0 (old is tracked so too: the paper's snap). Then
  ``track`` (default options).
  Printed: the share of points within 3 px of her outline (the blue-screen key
  of data/README.md: background where H 100-135, S >= 120, V >= 70 on OpenCV's
  HSV scale, a 5x5 opening, the largest connected component) at frame 1 and
  every 10th frame, and the point counts.
* ``libby``: DAVIS 2016 "libby" frame 0 with its mask (CC BY-NC 4.0, Perazzi
  et al., CVPR 2016; used, never shipped). Snakes of 16 points 6 px apart
  along the mask's outline, started on it and 2 or 4 px off it (both ways
  along the outline's normals), snapped (``snap_to_edges``, the default prep
  settings) with the paper's weights (old) and with the side term (new,
  ``fauna:insideSide`` "auto": no model), the sides learned where the snap
  starts (``snake snap``) or on the outline (as a track learns them at the
  reference frame): share of snapped points within 3 px of the mask boundary
  and their mean distance.

Pixels: x right, y down, origin at the top-left corner of the top-left pixel.
Without the data the script says so and exits 0. Nothing here is tuned to
these clips: the parameters are the documented defaults.

    python benchmarks/snake_auto_real.py [--data ../shared/data] [--skip-track]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from _footage import (
    DEFAULT_DATA,
    boundary_distance,
    cli_env,
    dancer_key,
    ingest_posed_dancer,
    points_by_frame,
    run,
    sample,
    set_snake_attribute,
    video_frames,
)

FRAMES = 90


def dancer(data: Path, work: Path, env, *, track: bool) -> None:
    video = data / "video" / "dancer.avi"
    bgr = video_frames(video, 1, FRAMES)
    dists = [boundary_distance(dancer_key(b)) for b in bgr]
    base = work / "dancer_base"
    ingest_posed_dancer(video, base, FRAMES, env)
    check = [1] + list(range(10, FRAMES + 1, 10))
    rows = {}
    for name, auto, snap in (
        ("old", ["--on-model"], ["--side-weight", "0"]),
        ("new", [], []),
        ("new-0", [], []),
    ):
        shot = work / f"dancer_{name}"
        subprocess.run(["cp", "-r", str(base), str(shot)], check=True)
        out = run(["snake", "auto", shot, "--frame", 1, *auto], env)
        run(["snake", "snap", shot, "--all", "--frame", 1, *snap], env)
        if name in ("old", "new-0"):  # tracked without the side term (and its search)
            set_snake_attribute(shot, "fauna:weight:side", 0.0, env)
        if track:
            run(["track", shot], env)
        pts = points_by_frame(shot, env)
        row = []
        for f in check:
            if f in pts:
                d = sample(dists[f - 1], pts[f])
                row.append((f, float(np.mean(d <= 3.0)), float(d.mean()), len(d)))
        rows[name] = row
        print(f"dancer {name}: {out.strip()}")
    print("dancer: share of points within 3 px of her outline (mean distance px, points)")
    print("  frame  " + "  ".join(f"{f:>17d}" for f, *_ in rows["new"]))
    for name, row in rows.items():
        print(f"  {name:5s}  " + "  ".join(f"{100 * s:5.1f}% ({m:5.1f}, {n:3d})" for _, s, m, n in row))


def outline_snakes(
    mask: np.ndarray, *, spacing: float = 6.0, per_snake: int = 16, border: float = 2.0
) -> list:
    """Snakes of ``per_snake`` points ``spacing`` px apart along the mask's outline."""
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(cs, key=cv2.contourArea).reshape(-1, 2).astype(float) + 0.5
    c = np.vstack([c, c[:1]])
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    t = np.arange(0, s[-1] - spacing / 2, spacing)
    pts = np.stack([np.interp(t, s, c[:, 0]), np.interp(t, s, c[:, 1])], axis=1)
    h, w = mask.shape
    ok = (pts[:, 0] > border) & (pts[:, 0] < w - border) & (pts[:, 1] > border) & (pts[:, 1] < h - border)
    out = []
    for i in range(0, len(pts), per_snake):
        piece = pts[i : i + per_snake][ok[i : i + per_snake]]
        if len(piece) >= 4:
            out.append(piece)
    return out


def libby(data: Path) -> None:
    from fauna_usd.contours import Reference, SnakeParams
    from fauna_usd.contours.params import polyline_normals
    from fauna_usd.contours.snap import snap_to_edges
    from fauna_usd.prep import PrepSettings, prepare

    d = data / "video" / "davis-libby"
    bgr = cv2.imread(str(d / "frames" / "00000.jpg"))
    mask = cv2.imread(str(d / "masks" / "00000.png"), cv2.IMREAD_GRAYSCALE) > 127
    dist = boundary_distance(mask)
    prep = prepare(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0, PrepSettings())
    snakes = outline_snakes(mask)
    print(f"libby frame 0: {len(snakes)} snakes, {sum(map(len, snakes))} points on the mask outline")
    print("  start            old                 side 1, learned     side 1, learned     side 0.5, learned")
    print("                                      at the start        on the outline      on the outline")
    h, w = mask.shape
    outward = []  # +1 where the polyline normals point out of the mask
    for s in snakes:
        q = np.clip(s + 3.0 * polyline_normals(s), 0, [w - 1, h - 1]).astype(int)
        outward.append(-1.0 if mask[q[:, 1], q[:, 0]].mean() > 0.5 else 1.0)
    for label, off in (
        ("on the outline", 0.0),
        ("2 px outside", 2.0),
        ("2 px inside", -2.0),
        ("4 px outside", 4.0),
        ("4 px inside", -4.0),
    ):
        res = []
        for params, learn_on_outline in (
            (SnakeParams(side=0.0), False),  # the paper's snap
            (SnakeParams(side=1.0), False),
            (SnakeParams(side=1.0), True),
            (SnakeParams(side=0.5), True),
        ):
            ds = []
            for s, sign in zip(snakes, outward):
                start = np.clip(s + sign * off * polyline_normals(s), 0, [w, h])
                ref = None
                if learn_on_outline:  # as in a track: learned at the reference frame
                    r0 = Reference.from_points(s, prep, params=params)
                    ref = Reference.from_points(start, prep, params=params)
                    ref = Reference(ref.lengths, ref.angles, ref.hues, sides=r0.sides)
                ds.append(sample(dist, snap_to_edges(start, prep, params, reference=ref)))
            ds = np.concatenate(ds)
            res.append((float(np.mean(ds <= 3.0)), float(ds.mean())))
        print(f"  {label:15s}" + "".join(f"  {100 * a:5.1f}% ({b:4.2f})      " for a, b in res))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="shared data folder")
    ap.add_argument("--clips", default="libby,dancer", help="comma-separated: libby, dancer")
    ap.add_argument("--skip-track", action="store_true", help="dancer: frame 1 only, no track")
    a = ap.parse_args(argv)
    if not (a.data / "video").exists():
        print(f"no data at {a.data} (expected video/dancer.avi, video/davis-libby): nothing measured")
        return 0
    env = cli_env()
    clips = [c.strip() for c in a.clips.split(",") if c.strip()]
    if "libby" in clips:
        libby(a.data)
    if "dancer" in clips:
        with tempfile.TemporaryDirectory(prefix="snake_auto_real_") as tmp:
            dancer(a.data, Path(tmp), env, track=not a.skip_track)
    return 0


if __name__ == "__main__":
    sys.exit(main())
