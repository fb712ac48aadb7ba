"""Review images: overlays like the paper's Figure 3 and motion-curve plots.

Overlays draw, on the plate: the model's ellipsoid outlines (orthographic
silhouettes, exact ellipses), each snake's tracked points, each anchor with
the line to the nearest point of its segment's longitudinal axis (as in the
paper's Figure 3), hidden points marked with a cross and lost points
(low confidence) with a hollow ring. Pixels: x right,
y down. No pxr here: the CLI verb reads the stage and passes arrays.
"""

from __future__ import annotations

import numpy as np

from . import rotations as rot
from .kinematics import Model, ellipsoid_world
from .projection import ImagePlane


def ellipse_outlines(
    model: Model, world_rot: np.ndarray, world_pos: np.ndarray, plane: ImagePlane, samples: int = 48
) -> np.ndarray:
    """Silhouette outlines of every ellipsoid, pixels ``(E, samples, 2)``.

    Under orthographic projection along Z the silhouette of the ellipsoid
    ``c + M u`` (``|u| = 1``) is the ellipse ``c_xy + L [cos t, sin t]`` with
    ``L = (P M P M^T)^(1/2)``, ``P`` dropping Z.
    """
    centers, axes = ellipsoid_world(model, world_rot, world_pos)
    m = axes * model.anatomy.radii[:, None, :]  # (E, 3, 3) unit sphere -> world
    pm = m[:, :2, :]  # (E, 2, 3)
    cov = pm @ np.swapaxes(pm, 1, 2)  # (E, 2, 2)
    w, v = np.linalg.eigh(cov)
    l_mat = v * np.sqrt(np.clip(w, 0, None))[:, None, :]  # (E, 2, 2)
    t = np.linspace(0, 2 * np.pi, samples, endpoint=False)
    circle = np.stack([np.cos(t), np.sin(t)])  # (2, S)
    pts = centers[:, None, :2] + np.einsum("eij,js->esi", l_mat, circle)
    return plane.world_to_pixels(pts)


def nearest_axis_points(world_rot, world_pos, hierarchy, segments, anchors_world) -> np.ndarray:
    """World XY of the nearest point on each anchor's projected segment axis ``(P, 2)``."""
    segs = np.asarray(segments, int)
    out = np.asarray(anchors_world, float)[:, :2].copy()
    body = segs >= 0
    if not np.any(body):
        return out
    s = segs[body]
    a = world_pos[s, :2]
    d = np.einsum("pij,pj->pi", world_rot[s], hierarchy.axes[s] * hierarchy.lengths[s, None])[:, :2]
    p = out[body]
    dd = np.einsum("pi,pi->p", d, d)
    u = np.clip(np.einsum("pi,pi->p", p - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    out[body] = a + u[:, None] * d
    return out


def draw_overlay(
    image: np.ndarray,
    *,
    plane: ImagePlane,
    outlines: np.ndarray | None = None,
    outline_colors: np.ndarray | None = None,
    snakes: dict | None = None,
    anchors: dict | None = None,
    label: str = "",
) -> np.ndarray:
    """Draw an overlay on a copy of ``image`` (float RGB 0..1), return uint8 RGB.

    Parameters
    ----------
    outlines : ndarray (E, S, 2), optional
        Ellipse outlines in pixels (:func:`ellipse_outlines`).
    outline_colors : ndarray (E, 3), optional
        RGB 0..1 per outline.
    snakes : dict, optional
        ``{name: (points px (K, 2), visible (K,) bool or None)}`` or
        ``{name: (points, visible, lost (K,) bool or None)}``: a lost point
        (confidence below its snake's ``fauna:lostThreshold``) is drawn as a
        hollow grey ring, a hidden one as a cross, others as a filled dot.
    anchors : dict, optional
        ``{name: (anchor px (K, 2), nearest-axis px (K, 2))}``.
    """
    import cv2

    img = np.clip(np.asarray(image, np.float32) * 255, 0, 255).astype(np.uint8).copy()
    sh = 4
    scale = 1 << sh

    def ip(p):
        return np.round(np.asarray(p) * scale).astype(np.int32)

    if outlines is not None:
        for e, poly in enumerate(outlines):
            c = (255, 255, 255) if outline_colors is None else tuple(int(255 * v) for v in outline_colors[e])
            cv2.polylines(img, [ip(poly)], True, c, 1, cv2.LINE_AA, sh)
    for _name, (a_px, axis_px) in (anchors or {}).items():
        for a, b in zip(a_px, axis_px):
            cv2.line(img, tuple(ip(a)), tuple(ip(b)), (80, 200, 255), 1, cv2.LINE_AA, sh)
    for _name, drawn in (snakes or {}).items():
        pts, vis = drawn[0], drawn[1]
        lost = drawn[2] if len(drawn) > 2 else None
        pts = np.asarray(pts, float)
        cv2.polylines(img, [ip(pts)], False, (255, 230, 0), 1, cv2.LINE_AA, sh)
        vis = np.ones(len(pts), bool) if vis is None else np.asarray(vis, bool)
        lost = np.zeros(len(pts), bool) if lost is None or len(lost) != len(pts) else np.asarray(lost, bool)
        for p, v, gone in zip(pts, vis, lost):
            q = tuple(ip(p))
            if gone:  # lost: a hollow ring
                cv2.circle(img, q, 3 * scale, (160, 160, 160), 1, cv2.LINE_AA, sh)
            elif v:
                cv2.circle(img, q, 2 * scale, (255, 60, 60), -1, cv2.LINE_AA, sh)
            else:  # hidden: a cross
                d = 3 * scale
                cv2.line(img, (q[0] - d, q[1] - d), (q[0] + d, q[1] + d), (255, 0, 255), 1, cv2.LINE_AA, sh)
                cv2.line(img, (q[0] - d, q[1] + d), (q[0] + d, q[1] - d), (255, 0, 255), 1, cv2.LINE_AA, sh)
    if label:
        cv2.putText(img, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def plot_curves(frames: np.ndarray, curves: dict, out_path, *, title: str, ylabel: str) -> None:
    """Plot ``{label: (values (T, C), channel names, style)}`` against frames into a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=100)
    for label, (values, channels, style) in curves.items():
        values = np.asarray(values, float).reshape(len(frames), -1)
        for c in range(values.shape[1]):
            ax.plot(frames, values[:, c], style, lw=1.0, color=f"C{c}", label=f"{channels[c]} {label}")
    ax.set_title(title)
    ax.set_xlabel("frame")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="best")
    fig.tight_layout()
    fig.savefig(str(out_path))
    plt.close(fig)


def euler_curves(quats: np.ndarray) -> np.ndarray:
    """Continuous (unwrapped) X, Y, Z joint angles in degrees for plotting ``(T, 3)``."""
    e = rot.to_euler_xyz(rot.make_continuous(quats, axis=0))
    return np.degrees(np.unwrap(np.radians(e), axis=0))
