"""Shared set-up of the real-footage benchmarks (contours_real, snake_auto_real, dancer_iou).

What is here, once: where the shared data are, the dancer's blue-screen key
used as truth, the boundary-distance and bilinear-sample measures, the
``fauna-usd`` subprocess runner, authoring one attribute on every snake, the
dancer stretch (frames, and the rough key pose at frame 1 a user would make
by eye), and the points of every snake by frame.

The truth key (``dancer_key``) is the benchmarks' own, from data/README.md:
background where H 100-135, S >= 120 and V >= 70 on OpenCV's HSV scale, a
5x5 opening, the largest connected component. The product's keyer
(``fauna-usd matte --key blue``, :mod:`fauna_usd.mattes.key`) is a different
method (colour difference, Otsu's threshold, no largest-component rule), so
a benchmark that gives the tracker a keyed matte never scores it against
the matte itself.

Pixels: x right, y down, origin at the top-left corner of the top-left pixel.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: ``../shared/data`` beside the repository (or beside its worktree folder).
DEFAULT_DATA = next(
    (p for p in (REPO.parent / "shared" / "data", REPO.parents[1] / "shared" / "data") if p.exists()),
    REPO.parent / "shared" / "data",
)
if str(REPO) not in sys.path:  # this checkout's fauna_usd, not an installed one
    sys.path.insert(0, str(REPO))
#: The rough key pose of the dancer at frame 1 (user input, by eye): root position (metres from
#: the plate centre) and upper-arm rotations (Euler XYZ degrees in the parent).
KEY_ROOT = "0.01,-0.20,0"
KEY_ARMS = {"upperArmL": "0,0,-85", "upperArmR": "0,0,85"}


def cli_env() -> dict:
    """The environment for ``python -m fauna_usd`` subprocesses: this repository first on the path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    return env


def dancer_key(bgr: np.ndarray) -> np.ndarray:
    """The dancer's silhouette (bool (H, W)) from the blue-screen key of data/README.md (the truth)."""
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    bg = (hsv[..., 0] >= 100) & (hsv[..., 0] <= 135) & (hsv[..., 1] >= 120) & (hsv[..., 2] >= 70)
    fg = cv2.morphologyEx((~bg).astype(np.uint8), cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if n < 2:
        return np.zeros(fg.shape, bool)
    return lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def boundary_distance(mask: np.ndarray) -> np.ndarray:
    """Distance (px, float32 (H, W)) from each pixel centre to the mask's boundary.

    Boundary pixels are those with a 4-neighbour of the other label (on both
    sides of the edge, so the edge itself lies 0.5 px from their centres);
    the image border is no boundary.
    """
    m = mask.astype(bool)
    edge = np.zeros_like(m)
    dx = m[:, 1:] != m[:, :-1]
    dy = m[1:, :] != m[:-1, :]
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:, :] |= dy
    edge[:-1, :] |= dy
    if not edge.any():
        return np.full(m.shape, 1e6, np.float32)
    d = cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.maximum(d - 0.5, 0.0)


def sample(img: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` at pixel positions ``pts`` (K, 2), fauna convention."""
    h, w = img.shape
    x = np.clip(pts[:, 0] - 0.5, 0, w - 1.001)
    y = np.clip(pts[:, 1] - 0.5, 0, h - 1.001)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    return (1 - fy) * ((1 - fx) * img[y0, x0] + fx * img[y0, x0 + 1]) + fy * (
        (1 - fx) * img[y0 + 1, x0] + fx * img[y0 + 1, x0 + 1]
    )


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two masks (values above 0.5 count)."""
    a, b = np.asarray(a) > 0.5, np.asarray(b) > 0.5
    return float((a & b).sum() / max((a | b).sum(), 1))


def run(cmd: list, env, cwd=None) -> str:
    """``fauna-usd CMD`` as a subprocess; its stdout, or exit naming the command on failure.

    ``cwd``: the folder it runs in (``python -m`` puts it first on the path: give
    another checkout's folder, with its ``PYTHONPATH`` in ``env``, to run that checkout).
    """
    r = subprocess.run(
        [sys.executable, "-m", "fauna_usd", *map(str, cmd)], capture_output=True, text=True, env=env, cwd=cwd
    )
    if r.returncode != 0:
        raise SystemExit(f"fauna-usd {' '.join(map(str, cmd))} failed:\n{r.stdout}\n{r.stderr}")
    return r.stdout


def set_snake_attribute(shot: Path, attr: str, value, env) -> None:
    """Author ``attr = value`` on every snake of the shot (setup layer); a float or a token/string."""
    code = (
        "import sys; from fauna_usd.stage.shot import Shot; from fauna_usd.stage.snakes import "
        "snake_prims\nshot = Shot.open(sys.argv[1])\nv = sys.argv[3]\n"
        "v = float(v) if sys.argv[4] == 'f' else v\nwith shot.editing('setup'):\n"
        "    for p in snake_prims(shot.stage): p.GetAttribute(sys.argv[2]).Set(v)\n"
        "shot.save('setup')"
    )
    kind = "f" if isinstance(value, (int, float)) else "s"
    subprocess.run([sys.executable, "-c", code, str(shot), attr, str(value), kind], check=True, env=env)


def video_frames(path: Path, first: int, count: int) -> list:
    """BGR frames ``first .. first + count - 1`` of a video (frames numbered from 1)."""
    cap = cv2.VideoCapture(str(path))
    out, i = [], 0
    while len(out) < count:
        ok, img = cap.read()
        if not ok:
            raise SystemExit(f"{path}: ends at frame {i}, expected {first + count - 1}")
        i += 1
        if i >= first:
            out.append(img)
    cap.release()
    return out


def video_length(path: Path) -> int:
    """Frame count the container reports."""
    cap = cv2.VideoCapture(str(path))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    return n


def ingest_posed_dancer(video: Path, shot: Path, frames: int, env) -> None:
    """Ingest dancer.avi frames 1..``frames`` with the human model and key the rough pose at frame 1."""
    run(["ingest", video, "--out", shot, "--model", "human", "--frames", f"1:{frames}"], env)
    run(["key", shot, "--frame", 1], env)
    run(["key", shot, "--frame", 1, "--translate", KEY_ROOT], env)
    for seg, r in KEY_ARMS.items():
        run(["key", shot, "--frame", 1, "--segment", seg, "--rotate", r], env)


def points_by_frame(shot: Path, env) -> dict:
    """``{frame: (N, 2)}`` of every snake's points (user or tracked), concatenated."""
    js = shot / "points.json"
    run(["snake", "points", shot, "--json", js], env)
    data = json.loads(js.read_text())
    out = {}
    for frames in data.values():
        for f, v in frames.items():
            out.setdefault(int(f), []).append(np.asarray(v["points"], float).reshape(-1, 2))
    return {f: np.concatenate(v) for f, v in out.items()}
