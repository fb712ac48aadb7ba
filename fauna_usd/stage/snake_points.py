"""FaunaSnake points: user points, tracked points and confidence, as numpy and json."""

from __future__ import annotations

import numpy as np
from pxr import Usd

from .snake_base import _frame_of, find_snake, snake_prims
from .sparse import sparse_samples


def user_points(prim: Usd.Prim) -> dict[int, np.ndarray]:
    """``{frame: (K, 2) pixels}`` of the user-placed points, merged across layers."""
    out = {}
    for t, v in sparse_samples(prim.GetAttribute("fauna:userPoints")).items():
        out[_frame_of(prim, t)] = np.asarray(v, dtype=float).reshape(-1, 2)
    return out


def tracked_points(prim: Usd.Prim) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """``{frame: ((K, 2) pixels, (K,) visible)}`` written by the tracker."""
    pts = prim.GetAttribute("fauna:points")
    vis = prim.GetAttribute("fauna:visible")
    out = {}
    if not pts:
        return out
    for t in pts.GetTimeSamples():
        p = np.asarray(pts.Get(t), dtype=float).reshape(-1, 2)
        v = np.asarray(vis.Get(t), dtype=bool) if vis else np.ones(len(p), bool)
        if v.shape != (len(p),):
            v = np.ones(len(p), bool)
        out[_frame_of(prim, t)] = (p, v)
    return out


def current_points(prim: Usd.Prim, frame: int) -> np.ndarray | None:
    """The points of a snake at ``frame``: user points there, else tracked, else None."""
    user = user_points(prim)
    if frame in user:
        return user[frame]
    tracked = tracked_points(prim)
    if frame in tracked:
        return tracked[frame][0]
    return None


def resolved_points(prim: Usd.Prim) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Every frame with points: user points win, tracked ones elsewhere.

    Returns ``{frame: ((K, 2) pixels, (K,) visible)}``; user frames count as
    visible unless the tracker recorded a visibility there.
    """
    out = dict(tracked_points(prim))
    for f, p in user_points(prim).items():
        vis = out[f][1] if f in out and len(out[f][1]) == len(p) else np.ones(len(p), bool)
        out[f] = (p, vis)
    return dict(sorted(out.items()))


def tracked_confidence(prim: Usd.Prim) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """``{frame: ((K,) confidence 0..1, (K,) lost)}`` written by the tracker
    (``fauna:confidence``, ``fauna:lost``; frames with a confidence only)."""
    conf = prim.GetAttribute("fauna:confidence")
    lost = prim.GetAttribute("fauna:lost")
    out = {}
    if not conf:
        return out
    for t in conf.GetTimeSamples():
        c = np.asarray(conf.Get(t), dtype=float)
        v = np.asarray(lost.Get(t), dtype=bool) if lost and lost.GetTimeSamples() else None
        if v is None or v.shape != c.shape:
            v = np.zeros(len(c), bool)
        out[_frame_of(prim, t)] = (c, v)
    return out


def points_json(stage: Usd.Stage, name: str | None = None) -> dict:
    """``{name: {"<frame>": {"points": [[x, y], ...], "visible": [bool, ...],
    "confidence": [float, ...], "lost": [bool, ...]}}}``.

    Pixels, x right, y down, origin at the top-left corner of the top-left
    pixel; every frame that has points (see :func:`resolved_points`).
    ``confidence`` (0..1) and ``lost`` are the tracker's
    (:func:`tracked_confidence`); user frames have confidence 1 and no lost
    point, and frames tracked without them leave them out.
    """
    prims = [find_snake(stage, name)] if name is not None else snake_prims(stage)
    out = {}
    for prim in prims:
        conf = tracked_confidence(prim)
        user = user_points(prim)
        frames = {}
        for f, (p, vis) in resolved_points(prim).items():
            rec = {"points": [[float(x), float(y)] for x, y in p], "visible": [bool(v) for v in vis]}
            if f in user:
                rec["confidence"] = [1.0] * len(p)
                rec["lost"] = [False] * len(p)
            elif f in conf and len(conf[f][0]) == len(p):
                rec["confidence"] = [round(float(c), 4) for c in conf[f][0]]
                rec["lost"] = [bool(v) for v in conf[f][1]]
            frames[str(f)] = rec
        out[prim.GetName()] = frames
    return out
