"""Generated test sequences for the contours room: a bright ellipse that
translates, rotates and deforms over a textured, noisy background, with its
true edge known analytically. Pixels: x right, y down, origin top-left corner."""

from __future__ import annotations

import cv2
import numpy as np

W, H = 160, 120
SUPER = 4  # supersampling factor for anti-aliased, sub-pixel exact drawing


def ellipse_at(f: int, n_frames: int = 30) -> tuple:
    """(cx, cy, a, b, angle_radians) at frame f: translate, rotate, deform."""
    s = f / (n_frames - 1)
    return (55.0 + 45.0 * s, 62.0 - 6.0 * s, 34.0 - 6.0 * s, 22.0 + 5.0 * s, np.radians(50.0 * s))


def ellipse_points(e, t) -> np.ndarray:
    """Points (len(t), 2) of ellipse ``e`` at parameters ``t`` (radians)."""
    cx, cy, a, b, th = e
    c, s = np.cos(th), np.sin(th)
    x = a * np.cos(t)
    y = b * np.sin(t)
    return np.stack([cx + c * x - s * y, cy + s * x + c * y], axis=-1)


def edge_distance(e, points) -> np.ndarray:
    """Distance (pixels) from each point to the ellipse edge, from the parametric
    curve sampled at 8000 parameters (spacing under 0.03 px for these sizes)."""
    t = np.linspace(0, 2 * np.pi, 8000, endpoint=False)
    curve = ellipse_points(e, t)
    d = np.linalg.norm(points[:, None, :] - curve[None], axis=2)
    return d.min(axis=1)


def texture(rng, shape=(H, W)) -> np.ndarray:
    """Smooth random texture around 0.3, amplitude about 0.08."""
    low = rng.normal(size=(shape[0] // 8 + 2, shape[1] // 8 + 2)).astype(np.float32)
    up = cv2.resize(low, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return 0.3 + 0.04 * up


def frame(
    f: int, *, seed: int = 0, n_frames: int = 30, noise: float = 0.03, fg=(0.9, 0.75, 0.6), hue_bg=False
) -> np.ndarray:
    """RGB float32 (H, W, 3) frame f."""
    rng = np.random.default_rng(seed)  # same background every frame
    bg = texture(rng)
    img = np.repeat(bg[..., None], 3, axis=2)
    if hue_bg:
        img = img * np.array([0.6, 0.9, 1.2], np.float32)
    cx, cy, a, b, th = ellipse_at(f, n_frames)
    mask = np.zeros((H * SUPER, W * SUPER), np.uint8)
    sh = 8  # fixed-point bits
    k = 1 << sh
    centre = (int(round((cx * SUPER - 0.5) * k)), int(round((cy * SUPER - 0.5) * k)))
    axes = (int(round(a * SUPER * k)), int(round(b * SUPER * k)))
    cv2.ellipse(mask, centre, axes, np.degrees(th), 0, 360, 255, -1, cv2.LINE_8, sh)
    m = cv2.resize(mask.astype(np.float32) / 255.0, (W, H), interpolation=cv2.INTER_AREA)
    img = img * (1 - m[..., None]) + np.asarray(fg, np.float32) * m[..., None]
    img = img + np.random.default_rng(1000 + f + 7919 * seed).normal(0, noise, img.shape)
    return np.clip(img, 0, 1).astype(np.float32)


def seed_points(f: int = 0, k: int = 16, n_frames: int = 30) -> np.ndarray:
    """k points on the true edge of frame f, an open polyline round the ellipse."""
    return ellipse_points(ellipse_at(f, n_frames), np.linspace(0, 2 * np.pi, k, endpoint=False))
