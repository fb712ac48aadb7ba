"""Batched rotation matrices and rotation vectors for the solver.

Matrices act on column vectors (``x -> m @ x``); angles are radians, positive
counter-clockwise about their axis (right-handed). World frame: X right, Y up,
Z the plate normal toward the viewer (paper 3.1). Quaternion helpers are in
:mod:`fauna_usd.rotations`.
"""

from __future__ import annotations

import numpy as np


def _rodrigues(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` about unit ``axes (k, 3)`` by ``angles (k,)``."""
    x, y, z = axes[:, 0], axes[:, 1], axes[:, 2]
    c, s = np.cos(angles), np.sin(angles)
    C = 1.0 - c
    m = np.empty((len(angles), 3, 3))
    m[:, 0, 0] = c + x * x * C
    m[:, 0, 1] = x * y * C - z * s
    m[:, 0, 2] = x * z * C + y * s
    m[:, 1, 0] = y * x * C + z * s
    m[:, 1, 1] = c + y * y * C
    m[:, 1, 2] = y * z * C - x * s
    m[:, 2, 0] = z * x * C - y * s
    m[:, 2, 1] = z * y * C + x * s
    m[:, 2, 2] = c + z * z * C
    return m


def _rot_about_xy(nx: np.ndarray, ny: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` about unit axes ``(nx, ny, 0)`` in the plate,
    angles given by their cosines ``c`` and sines ``s`` (Rodrigues with ``z = 0``)."""
    C = 1.0 - c
    nxy = nx * ny * C
    m = np.empty((len(c), 3, 3))
    m[:, 0, 0] = c + nx * nx * C
    m[:, 0, 1] = nxy
    m[:, 0, 2] = ny * s
    m[:, 1, 0] = nxy
    m[:, 1, 1] = c + ny * ny * C
    m[:, 1, 2] = -nx * s
    m[:, 2, 0] = -ny * s
    m[:, 2, 1] = nx * s
    m[:, 2, 2] = c
    return m


def _rot_z_cs(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` about world Z with cosines ``c`` and sines ``s``."""
    m = np.zeros((len(c), 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1], m[:, 2, 2] = c, -s, s, c, 1.0
    return m


def _rot_z(angles: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` about world Z by ``angles (k,)``."""
    return _rot_z_cs(np.cos(angles), np.sin(angles))


def _rot2(points: np.ndarray, ang: float) -> np.ndarray:
    """Points ``(k, 2)`` on the plate (X, Y) turned by ``ang`` about the plate origin."""
    c, s = np.cos(ang), np.sin(ang)
    return np.column_stack([c * points[:, 0] - s * points[:, 1], s * points[:, 0] + c * points[:, 1]])


def _rotvec_matrices(rv: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` of rotation vectors ``(k, 3)`` (radians)."""
    ang = np.sqrt(np.sum(rv * rv, axis=1))
    axes = rv / np.where(ang > 0, ang, 1.0)[:, None]
    return _rodrigues(axes, ang)


def _matrix_rotvecs(m: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(k, 3)`` (radians) of rotation matrices ``(k, 3, 3)``, angles below pi."""
    v = np.empty((len(m), 3))
    v[:, 0], v[:, 1], v[:, 2] = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    v = 0.5 * v  # sin(angle) * axis
    s = np.sqrt(np.sum(v * v, axis=1))
    ang = np.arctan2(s, 0.5 * (m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2] - 1.0))
    return v * np.where(s > 1e-300, ang / np.where(s > 1e-300, s, 1.0), 1.0)[:, None]


def _mv(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix times vector, ``(k, 3, 3) @ (k, 3)``."""
    return (m @ v[..., None])[..., 0]
