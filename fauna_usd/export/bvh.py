"""Export a solved creature as a BVH motion file.

One joint per segment (names = segment names), the root with six channels
``Xposition Yposition Zposition Zrotation Yrotation Xrotation`` and the
others with three rotation channels in the same order (intrinsic Z, then
Y, then X, the common BVH convention), offsets = rest offsets (of the model as given: a shot's model has its
proportions applied, :mod:`fauna_usd.proportions`), an End Site
along the axis of every leaf segment. Lengths are world units times
``scale`` (``scale=100`` turns metres into centimetres).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import rotations as rot
from ..kinematics import Model


def _zyx_degrees(q: np.ndarray) -> np.ndarray:
    """Intrinsic Z-Y-X angles (degrees) with ``R = Rz(z) @ Ry(y) @ Rx(x)``: returns (z, y, x)."""
    e = rot.to_euler_xyz(q)  # (x, y, z) with R = Rz Ry Rx
    return e[..., ::-1]


def export_bvh(
    model: Model,
    root_translate: np.ndarray,
    rotations: np.ndarray,
    out_path: str | Path,
    *,
    fps: float,
    scale: float = 1.0,
) -> None:
    """Write a BVH file of the motion (atomically).

    Parameters
    ----------
    model : Model
    root_translate : ndarray, shape (T, 3)
        Root joint positions in world, world units.
    rotations : ndarray, shape (T, N, 4)
        Joint rotations (x, y, z, w) relative to the parent.
    fps : float
        Frames per second (Frame Time = 1 / fps).
    scale : float
        Factor applied to every length.
    """
    h = model.hierarchy
    lines = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if h.parents[i] < 0 else "JOINT"
        off = (h.rest_offsets[i] if h.parents[i] >= 0 else np.zeros(3)) * scale
        lines.append(f"{pad}{kind} {h.names[i]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        if h.parents[i] < 0:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
        else:
            lines.append(f"{pad}\tCHANNELS 3 Zrotation Yrotation Xrotation")
        kids = h.children(i)
        for c in kids:
            emit(int(c), depth + 1)
        if len(kids) == 0:
            end = h.axes[i] * h.lengths[i] * scale
            lines.append(f"{pad}\tEnd Site")
            lines.append(f"{pad}\t{{")
            lines.append(f"{pad}\t\tOFFSET {end[0]:.6f} {end[1]:.6f} {end[2]:.6f}")
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")

    emit(0, 0)
    order = [0]
    # Channel order in the MOTION section follows the depth-first HIERARCHY order.
    order = []

    def walk(i: int) -> None:
        order.append(i)
        for c in h.children(i):
            walk(int(c))

    walk(0)
    angles = _zyx_degrees(np.asarray(rotations, float))  # (T, N, 3)
    frames = np.concatenate(
        [np.asarray(root_translate, float) * scale, angles[:, order].reshape(len(angles), -1)], axis=1
    )
    lines.append("MOTION")
    lines.append(f"Frames: {len(frames)}")
    lines.append(f"Frame Time: {1.0 / fps:.8f}")
    lines.extend(" ".join(f"{v:.6f}" for v in row) for row in frames)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.tmp{os.getpid()}")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, out_path)
