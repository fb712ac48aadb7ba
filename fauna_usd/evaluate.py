"""Accuracy of a solved motion against ground truth (synthetic shots, paper section 4).

Figures, per frame and joint, then averaged:

* **position error**, millimetres: distance between estimated and true world
  joint positions (segment origins, forward kinematics of both poses),
  times ``meters_per_unit * 1000``;
* **angle error**, degrees: angle of the rotation between estimated and true
  world orientations of each segment (:func:`fauna_usd.rotations.angle_between`);
* **2D error**, pixels: distance between the joints' projections on the plate
  (:meth:`fauna_usd.projection.ImagePlane.world_to_pixels`).

The same figures for the poses interpolated from the key poses alone
(section 3.3) are the baseline a tracker has to beat. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from . import rotations as rot
from .errors import InputError
from .kinematics import Model, forward_kinematics
from .projection import ImagePlane

#: Figures reported, with units.
METRICS = {"position_mm": "mm", "angle_deg": "deg", "pixels": "px"}


def world_frames(model: Model, root_xform: np.ndarray, rotations: np.ndarray):
    """FK from root xformOp:translate values ``(T, 3)`` (rest offset included)."""
    return forward_kinematics(
        model.hierarchy, rotations, np.asarray(root_xform, float) - model.hierarchy.rest_offsets[0]
    )


def pose_errors(
    est_rot: np.ndarray,
    est_pos: np.ndarray,
    true_rot: np.ndarray,
    true_pos: np.ndarray,
    plane: ImagePlane,
    *,
    meters_per_unit: float = 1.0,
) -> dict:
    """Per-frame, per-joint errors between two pose sequences given as world frames.

    Parameters
    ----------
    est_rot, true_rot : ndarray, shape (T, J, 3, 3)
        World rotations of the joints' segments.
    est_pos, true_pos : ndarray, shape (T, J, 3)
        World joint positions, world units.
    plane : ImagePlane
        The plate, for the 2D error.
    meters_per_unit : float
        The stage's metersPerUnit.

    Returns
    -------
    dict
        ``position_mm``, ``angle_deg``, ``pixels``: arrays ``(T, J)``.
    """
    shapes = {est_rot.shape, true_rot.shape}
    if len(shapes) != 1 or est_pos.shape != true_pos.shape or est_pos.shape[:2] != est_rot.shape[:2]:
        raise InputError(
            f"pose shapes differ: {est_rot.shape}, {true_rot.shape}, {est_pos.shape}, {true_pos.shape}"
        )
    if not meters_per_unit > 0:
        raise InputError(f"metersPerUnit must be positive, got {meters_per_unit}")
    pos = np.linalg.norm(est_pos - true_pos, axis=-1) * meters_per_unit * 1000.0
    ang = np.degrees(rot.angle_between(rot.from_matrix(est_rot), rot.from_matrix(true_rot)))
    px = np.linalg.norm(plane.world_to_pixels(est_pos) - plane.world_to_pixels(true_pos), axis=-1)
    return {"position_mm": pos, "angle_deg": ang, "pixels": px}


def summarize(errors: dict, frames, joints) -> dict:
    """JSON-ready summary: overall means and maxima, per-frame and per-joint means."""
    out = {"overall": {}, "max": {}, "per_frame": {}, "per_joint": {}}
    for k in METRICS:
        e = errors[k]
        out["overall"][k] = float(e.mean())
        out["max"][k] = float(e.max())
        out["per_frame"][k] = [float(v) for v in e.mean(axis=1)]
        out["per_joint"][k] = {j: float(v) for j, v in zip(joints, e.mean(axis=0))}
    out["frames"] = [int(f) for f in frames]
    return out


def plot_errors(report: dict, path) -> None:
    """PNG of per-frame errors (tracked, filtered, key interpolation), one panel per figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(METRICS), 1, figsize=(8, 7), sharex=True)
    for ax, (k, unit) in zip(axes, METRICS.items()):
        for label, style in (("keys", "--"), ("track", "-"), ("filtered", ":")):
            part = report.get(label)
            if part:
                ax.plot(
                    part["frames"],
                    part["per_frame"][k],
                    style,
                    label=f"{label} (mean {part['overall'][k]:.3g} {unit})",
                )
        ax.set_ylabel(f"{k.split('_')[0]} [{unit}]")
        ax.legend(loc="upper left", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("frame")
    fig.suptitle("mean per-joint error against truth")
    fig.tight_layout()
    fig.savefig(str(path), dpi=90)
    plt.close(fig)
