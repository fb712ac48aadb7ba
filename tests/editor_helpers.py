"""Shared set-up of the editor tests added with the out-of-plane posing, scaling and layers.

``write_tracked`` puts what the tracker writes for one snake at one frame into solve.usda
(``fauna:points``, ``fauna:visible``, ``fauna:confidence``, ``fauna:lost``), so the
page's drawing of tracked, lost and hidden points can be checked without running a track.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_tracked(shot_dir: Path, name: str, frame: int, points, visible, lost, confidence=None) -> None:
    """Author snake ``name``'s tracked points at ``frame`` in ``shot_dir/solve.usda``."""
    from pxr import Sdf, Vt

    pts = np.asarray(points, np.float32).reshape(-1, 2)
    conf = np.where(lost, 0.05, 0.9) if confidence is None else np.asarray(confidence, float)
    lay = Sdf.Layer.FindOrOpen(str(shot_dir / "solve.usda"))
    spec = Sdf.CreatePrimInLayer(lay, f"/Shot/Snakes/{name}")
    T = Sdf.ValueTypeNames
    values = {
        "fauna:points": (T.Float2Array, Vt.Vec2fArray.FromNumpy(pts)),
        "fauna:visible": (T.BoolArray, Vt.BoolArray([bool(v) for v in visible])),
        "fauna:confidence": (T.FloatArray, Vt.FloatArray.FromNumpy(conf.astype(np.float32))),
        "fauna:lost": (T.BoolArray, Vt.BoolArray([bool(v) for v in lost])),
    }
    for attr, (type_name, value) in values.items():
        if attr not in spec.attributes:
            Sdf.AttributeSpec(spec, attr, type_name)
        lay.SetTimeSample(spec.path.AppendProperty(attr), float(frame), value)
    lay.Save()


def tracked_tail(shot_dir: Path, frame: int = 10, shift=(0.0, 10.0)):
    """Snake tail1 tracked at ``frame``: its user points of frame 9 moved by ``shift`` pixels,
    point 1 lost and point 3 hidden. Returns ``(points (5, 2), visible (5,), lost (5,))``."""
    from editor_shot import user_points

    pts = user_points(shot_dir, "tail1")[9] + np.asarray(shift, float)
    visible = np.array([True, True, True, False, True])
    lost = np.array([False, True, False, False, False])
    write_tracked(shot_dir, "tail1", frame, pts, visible, lost)
    return pts, visible, lost
