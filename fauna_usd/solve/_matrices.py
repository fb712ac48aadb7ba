"""Batched rotation matrices and rotation vectors for the solver.

Matrices act on column vectors (``x -> m @ x``); angles are radians, positive
counter-clockwise about their axis (right-handed). World frame: X right, Y up,
Z the plate normal toward the viewer (paper 3.1). Quaternion helpers are in
:mod:`fauna_usd.rotations`.
"""

from __future__ import annotations

import numpy as np


def _rodrigues(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` about unit ``axes (k, 3)`` by ``angles (k,)``.

    Entry by entry ``c + x x C`` on the diagonal and ``x y C -/+ z s`` off it (``C = 1 - c``),
    the outer products and the ``s`` terms made for all entries at once."""
    c, s = np.cos(angles), np.sin(angles)
    C = 1.0 - c
    m = axes[:, :, None] * axes[:, None, :]  # x x, x y, ... (x y and y x are the same number)
    m *= C[:, None, None]
    xs, ys, zs = (axes * s[:, None]).T
    m.reshape(-1, 9)[:, ::4] += c[:, None]
    m[:, 0, 1] -= zs
    m[:, 0, 2] += ys
    m[:, 1, 0] += zs
    m[:, 1, 2] -= xs
    m[:, 2, 0] -= ys
    m[:, 2, 1] += xs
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


#: Entries ``(2, 1), (0, 2), (1, 0)`` and their transposes of a rotation matrix: its skew part.
_SKEW_A, _SKEW_B = np.array([2, 0, 1]), np.array([1, 2, 0])


def _matrix_rotvecs(m: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(k, 3)`` (radians) of rotation matrices ``(k, 3, 3)``, angles below pi."""
    v = 0.5 * (m[:, _SKEW_A, _SKEW_B] - m[:, _SKEW_B, _SKEW_A])  # sin(angle) * axis
    s = np.sqrt((v * v).sum(axis=1))
    ang = np.arctan2(s, 0.5 * (m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2] - 1.0))
    return v * np.where(s > 1e-300, ang / np.where(s > 1e-300, s, 1.0), 1.0)[:, None]


def _mv(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix times vector, ``(k, 3, 3) @ (k, 3)``."""
    return (m @ v[..., None])[..., 0]
