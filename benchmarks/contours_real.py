"""Fauna snakes on real footage against the true outline (issue 14, "What it must show").

For each clip: a temporary shot is ingested (``fauna-usd ingest ... --frames``),
snakes are seeded on the first frame's true boundary (the outline split by arc
length into snakes of ``--points-per-snake`` points ``--spacing`` px apart),
``fauna-usd track --snakes-only`` carries them, and the tracked points
(``fauna-usd snake points --json``) are compared with the true boundary of
every later frame. Two peers run on the same seeds: plain OpenCV pyramidal
Lucas-Kanade (``cv2.calcOpticalFlowPyrLK``, frame to frame, OpenCV's default
21x21 window, 3 levels) and points left still.

Clips (in ``--data``, default ``../shared/data`` beside the repository):

* ``video/davis-libby``: DAVIS 2016 "libby", 49 JPEG frames with true masks
  (CC BY-NC 4.0, Perazzi et al., CVPR 2016: used here, never shipped).
* ``video/dancer.avi``: no masks; the truth is the blue-screen key of
  ``data/README.md`` (background where H 100-135, S >= 120 and V >= 70 on
  OpenCV's HSV scale, a 5x5 opening, the largest connected component).
  The stretch is fixed by a rule, not by its score: the 90 frames centred on
  the middle of the clip (video frames are numbered from 1).

With ``--mattes`` each clip is tracked a second time with mattes (the
matte term of the snakes' edge energy, ``fauna:prep:matteWeight``):
libby's true masks as a studio's roto (``ingest --mattes``: an upper bound,
the truth is the matte), the dancer keyed by ``fauna-usd matte --key blue``
(the product's colour-difference keyer, not the truth key); the mattes'
mean IoU with the truth is printed beside.

Printed per clip: mean distance of tracked points to the true boundary (px),
share within 3 px, the same for LK and still points, and the track's wall
time per frame (ms, from ``track``'s own summary). Overlays (true boundary
green, tracked points red, LK blue) of a few frames go to ``--out``.

Pixels: x right, y down, origin at the top-left corner of the top-left pixel.
Without the data the script says so and exits 0.

    python benchmarks/contours_real.py --out /tmp/contours_real [--mattes]
"""

from __future__ import annotations

import argparse
import json
import re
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
    iou,
    run,
    sample,
    set_snake_attribute,
    video_frames,
    video_length,
)

STRETCH = 90  # dancer frames


def seed_snakes(mask: np.ndarray, *, spacing: float, per_snake: int, border: float) -> list[np.ndarray]:
    """Snakes along the outer outline of the mask's largest region.

    The outline is resampled every ``spacing`` px of arc length; points within
    ``border`` px of the image border (no true edge there) are dropped, and the
    remaining runs are cut into snakes of ``per_snake`` points (shorter tails
    of at least 4 points are kept).
    """
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(cs, key=cv2.contourArea).reshape(-1, 2).astype(float) + 0.5
    c = np.vstack([c, c[:1]])
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    t = np.arange(0, s[-1] - spacing / 2, spacing)
    pts = np.stack([np.interp(t, s, c[:, 0]), np.interp(t, s, c[:, 1])], axis=1)
    h, w = mask.shape
    ok = (pts[:, 0] > border) & (pts[:, 0] < w - border) & (pts[:, 1] > border) & (pts[:, 1] < h - border)
    if ok.all():
        runs = [pts]
    else:  # start at a dropped point so that no run wraps around the start
        k = int(np.nonzero(~ok)[0][0])
        pts, ok = np.roll(pts, -k, axis=0), np.roll(ok, -k)
        runs, cur = [], []
        for p, o in zip(pts, ok):
            if o:
                cur.append(p)
            elif cur:
                runs.append(np.array(cur))
                cur = []
        if cur:
            runs.append(np.array(cur))
    out = []
    for r in runs:
        for i in range(0, len(r), per_snake):
            piece = r[i : i + per_snake]
            if len(piece) >= 4:
                out.append(piece)
    return out


def lk_track(greys: list, seeds: list) -> list[np.ndarray]:
    """Plain pyramidal LK, frame to frame; lost points stay where they were."""
    p = np.concatenate(seeds).astype(np.float32) - 0.5
    out = [p + 0.5]
    for a, b in zip(greys[:-1], greys[1:]):
        q, st, _ = cv2.calcOpticalFlowPyrLK(a, b, p.reshape(-1, 1, 2), None, winSize=(21, 21), maxLevel=3)
        q = q.reshape(-1, 2)
        ok = st.reshape(-1).astype(bool) & np.all(np.isfinite(q), axis=1)
        p = np.where(ok[:, None], q, p)
        out.append(p + 0.5)
    return out


def set_snake_attrs(shot: Path, values: dict, env) -> None:
    """Author ``{snake name: {attribute: value}}`` on the shot's snakes (setup layer)."""
    code = (
        "import json, sys; from fauna_usd.stage.shot import Shot; from fauna_usd.stage.snakes import "
        "snake_prims\nshot = Shot.open(sys.argv[1]); values = json.loads(sys.argv[2])\n"
        "with shot.editing('setup'):\n"
        "    for p in snake_prims(shot.stage):\n"
        "        for a, v in values.get(p.GetName(), {}).items(): p.GetAttribute(a).Set(v)\n"
        "shot.save('setup')"
    )
    subprocess.run([sys.executable, "-c", code, str(shot), json.dumps(values)], check=True, env=env)


def inside_sides(mask: np.ndarray, seeds: list) -> list:
    """``fauna:insideSide`` of each seed snake: the side of its point order
    (walking first to last on screen) where the mask is, as the user who drew
    the snake on the subject's outline knows it. "right" is along the normals
    ``[-t_y, t_x]`` of the tangents ``t`` (pixels, y down)."""
    out = []
    h, w = mask.shape
    for s in seeds:
        t = np.gradient(s, axis=0)
        n = np.stack([-t[:, 1], t[:, 0]], axis=1) / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
        q = s + 2.0 * n
        r = np.clip(np.floor(q[:, 1]).astype(int), 0, h - 1)
        c = np.clip(np.floor(q[:, 0]).astype(int), 0, w - 1)
        out.append("right" if mask[r, c].mean() > 0.5 else "left")
    return out


def load_clip(name: str, data: Path):
    """(plates argument, --frames A:B, frame numbers, BGR frames, true masks) of a clip."""
    if name == "davis-libby":
        d = data / "video" / "davis-libby"
        files = sorted((d / "frames").glob("*.jpg"))
        frames = [int(f.stem) for f in files]
        bgr = [cv2.imread(str(f)) for f in files]
        masks = [cv2.imread(str(d / "masks" / f"{f.stem}.png"), cv2.IMREAD_GRAYSCALE) > 127 for f in files]
        return d / "frames", f"{frames[0]}:{frames[-1]}", frames, bgr, masks
    path = data / "video" / "dancer.avi"
    first = 1 + (video_length(path) - STRETCH) // 2  # the middle of the clip, frames numbered from 1
    frames = list(range(first, first + STRETCH))
    bgr = video_frames(path, first, STRETCH)
    return path, f"{frames[0]}:{frames[-1]}", frames, bgr, [dancer_key(b) for b in bgr]


def evaluate(tracks: list, dists: list) -> tuple[float, float]:
    """Mean distance (px) and share within 3 px over every frame after the first."""
    d = np.concatenate([sample(dt, p) for p, dt in zip(tracks[1:], dists[1:])])
    return float(d.mean()), float(np.mean(d <= 3.0))


def overlay(bgr, mask, ours, lk, label):
    img = bgr.copy()
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(img, cs, -1, (0, 255, 0), 1)
    for pts, col in ((lk, (255, 120, 0)), (ours, (0, 0, 255))):
        for p in pts:
            cv2.circle(img, (int(round(p[0] * 4 - 2)), int(round(p[1] * 4 - 2))), 8, col, -1, cv2.LINE_AA, 2)
    cv2.putText(img, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def track_clip(
    name: str,
    data: Path,
    plates,
    span: str,
    frames: list,
    seeds: list,
    first_mask,
    args,
    env,
    *,
    mattes: bool,
):
    """Ingest, seed, ``track --snakes-only``: the tracked points per frame, ms per frame and
    the shot's mattes (``{frame: (H, W)}``, empty without ``mattes``)."""
    from fauna_usd.mattes import read_matte

    with tempfile.TemporaryDirectory(prefix=f"contours_real_{name}_") as tmp:
        shot = Path(tmp) / "shot"
        extra = []
        if mattes and name == "davis-libby":  # the true masks as a studio's roto
            extra = ["--mattes", data / "video" / "davis-libby" / "masks"]
        run(["ingest", plates, "--out", shot, "--frames", span, *extra], env)
        if mattes and name == "dancer":  # the product's keyer, not the truth key
            run(["matte", shot, "--key", "blue"], env)
        if mattes and args.matte_weight is not None:
            run(["matte", shot, "--weight", args.matte_weight], env)
        for i, s in enumerate(seeds):
            pts = " ".join(f"{x:.3f},{y:.3f}" for x, y in s)
            run(["snake", "add", shot, "--name", f"s{i:02d}", "--frame", frames[0], "--points", pts], env)
        if args.propagation:
            set_snake_attribute(shot, "fauna:propagation", args.propagation, env)
        attrs = {f"s{i:02d}": dict(args.set) for i in range(len(seeds))}
        if not args.auto_inside:
            for i, side in enumerate(inside_sides(first_mask, seeds)):
                attrs[f"s{i:02d}"].setdefault("fauna:insideSide", side)
        if any(attrs.values()):
            set_snake_attrs(shot, attrs, env)
        log = run(["track", shot, "--snakes-only"], env)
        m = re.search(r"tracked (\d+) frames in ([0-9.]+) s", log)
        ms = 1000.0 * float(m.group(2)) / int(m.group(1)) if m else float("nan")
        js = Path(tmp) / "points.json"
        run(["snake", "points", shot, "--json", js], env)
        got = json.loads(js.read_text())
        held = {}
        if mattes:
            for f in frames:
                held[f] = read_matte(shot / "mattes" / f"matte.{f:04d}.png")
    ours = [
        np.concatenate([np.asarray(got[f"s{i:02d}"][str(f)]["points"], float) for i in range(len(seeds))])
        for f in frames
    ]
    return ours, ms, held


def bench_clip(name: str, data: Path, out: Path, args, env) -> dict:
    plates, span, frames, bgr, masks = load_clip(name, data)
    dists = [boundary_distance(m) for m in masks]
    seeds = seed_snakes(masks[0], spacing=args.spacing, per_snake=args.points_per_snake, border=args.border)
    ours, ms, _ = track_clip(name, data, plates, span, frames, seeds, masks[0], args, env, mattes=False)
    greys = [cv2.cvtColor(b, cv2.COLOR_BGR2GRAY) for b in bgr]
    lk = lk_track(greys, seeds)
    still = [np.concatenate(seeds)] * len(frames)
    res = {
        "clip": name,
        "frames": f"{frames[0]}..{frames[-1]}",
        "snakes": len(seeds),
        "points": int(sum(len(s) for s in seeds)),
        "ms": ms,
    }
    for key, tr in (("ours", ours), ("lk", lk), ("still", still)):
        res[key] = evaluate(tr, dists)
    if args.mattes:
        matted, res["ms_matte"], held = track_clip(
            name, data, plates, span, frames, seeds, masks[0], args, env, mattes=True
        )
        res["matte"] = evaluate(matted, dists)
        res["matte_iou"] = float(np.mean([iou(held[f], m) for f, m in zip(frames, masks)]))
    out.mkdir(parents=True, exist_ok=True)
    picks = sorted({0, len(frames) // 3, 2 * len(frames) // 3, len(frames) - 1})
    tiles = [overlay(bgr[k], masks[k], ours[k], lk[k], f"{name} frame {frames[k]}") for k in picks]
    cv2.imwrite(str(out / f"{name}.png"), np.concatenate(tiles, axis=1))
    return res


def _attr_value(text: str) -> tuple:
    """``ATTR=VALUE`` -> (attr, float or str)."""
    name, sep, value = text.partition("=")
    if not sep or not name.startswith("fauna:"):
        raise argparse.ArgumentTypeError(f"expected fauna:ATTR=VALUE, got {text!r}")
    try:
        return name, float(value)
    except ValueError:
        return name, value


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="shared data folder")
    ap.add_argument(
        "--out",
        type=Path,
        default=Path(tempfile.gettempdir()) / "contours_real",
        help="folder for the overlay images",
    )
    ap.add_argument("--clips", default="davis-libby,dancer", help="comma-separated clips")
    ap.add_argument("--spacing", type=float, default=6.0, help="seed point spacing along the outline, px (6)")
    ap.add_argument("--points-per-snake", type=int, default=16, help="points per snake (16)")
    ap.add_argument(
        "--border",
        type=float,
        default=2.0,
        help="seed points this close to the image border are dropped, px (2)",
    )
    ap.add_argument(
        "--propagation", default="", help="fauna:propagation of every snake (default: the schema's)"
    )
    ap.add_argument(
        "--mattes",
        action="store_true",
        help="also track with mattes: libby's true masks as a roto (ingest --mattes), the dancer "
        "keyed by `fauna-usd matte --key blue` (not the truth key)",
    )
    ap.add_argument(
        "--matte-weight", type=float, help="with --mattes: fauna:prep:matteWeight (default: the schema's, 1)"
    )
    ap.add_argument(
        "--auto-inside",
        action="store_true",
        help="leave fauna:insideSide at 'auto' (default: the side the first mask is on, as the user knows it)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        type=_attr_value,
        metavar="ATTR=VALUE",
        help="author a FaunaSnake attribute on every snake, e.g. fauna:weight:side=0 (repeatable)",
    )
    args = ap.parse_args(argv)
    need = {
        "davis-libby": args.data / "video" / "davis-libby" / "masks",
        "dancer": args.data / "video" / "dancer.avi",
    }
    clips = [c for c in args.clips.split(",") if c]
    missing = [c for c in clips if c not in need or not need[c].exists()]
    if missing:
        print(
            f"contours_real: no data for {', '.join(missing)} under {args.data} "
            "(see the docstring); nothing measured"
        )
        return 0
    env = cli_env()
    rows = [bench_clip(c, args.data, args.out, args, env) for c in clips]
    print(
        f"{'clip':12s} {'frames':>10s} {'pts':>4s} | {'mean px':>8s} {'<=3px':>6s} | "
        f"{'LK px':>7s} {'<=3px':>6s} | {'still px':>8s} {'<=3px':>6s} | {'ms/frame':>8s}"
    )
    for r in rows:
        print(
            f"{r['clip']:12s} {r['frames']:>10s} {r['points']:4d} | {r['ours'][0]:8.1f} "
            f"{100 * r['ours'][1]:5.0f}% | {r['lk'][0]:7.1f} {100 * r['lk'][1]:5.0f}% | "
            f"{r['still'][0]:8.1f} {100 * r['still'][1]:5.0f}% | {r['ms']:8.1f}"
        )
        if "matte" in r:
            print(
                f"{'  + mattes':12s} {'':>10s} {'':>4s} | {r['matte'][0]:8.1f} {100 * r['matte'][1]:5.0f}% | "
                f"matte IoU vs truth {r['matte_iou']:.3f} {'':>6s} | {r['ms_matte']:8.1f}"
            )
    print(f"overlays in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
