"""Unit quaternions and rotation matrices, vectorised over leading axes.

Quaternions are arrays of shape ``(..., 4)`` laid out ``(x, y, z, w)``
(scalar last), the layout of ``Vt.QuatfArray`` numpy views and of SciPy.
Rotation matrices are ``(..., 3, 3)`` acting on column vectors:
``v_parent = R @ v_child``. Angles are radians unless a name says degrees.
Pure numpy.
"""

from __future__ import annotations

import numpy as np

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def normalize(q: np.ndarray) -> np.ndarray:
    """Return ``q`` scaled to unit length (shape kept)."""
    q = np.asarray(q, dtype=float)
    n = np.sqrt(np.add.reduce(q * q, axis=-1, keepdims=True))  # np.linalg.norm's numbers, less overhead
    return q / np.where(n == 0.0, 1.0, n)


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    q = np.array(q, dtype=float)
    q[..., :3] *= -1.0
    return q


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternion rotating by ``angle`` (radians) about ``axis`` (normalised here)."""
    axis = normalize(axis)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([axis * np.sin(half), np.cos(half)], axis=-1)


def from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Quaternion from a rotation vector (axis times angle, radians)."""
    rv = np.asarray(rv, dtype=float)
    angle = np.linalg.norm(rv, axis=-1)
    small = angle < 1e-12
    safe = np.where(small, 1.0, angle)
    s = np.where(small, 0.5, np.sin(0.5 * angle) / safe)
    return np.concatenate([rv * s[..., None], np.cos(0.5 * angle)[..., None]], axis=-1)


def to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (radians) of a unit quaternion, angle in [0, pi]."""
    q = normalize(q)
    q = np.where(q[..., 3:4] < 0.0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 3])
    scale = np.where(s < 1e-12, 2.0, angle / np.where(s < 1e-12, 1.0, s))
    return q[..., :3] * scale[..., None]


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)``."""
    x, y, z, w = np.moveaxis(normalize(q), -1, 0)
    m = np.empty(np.shape(x) + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = (
        1 - 2 * (y * y + z * z),
        2 * (x * y - z * w),
        2 * (x * z + y * w),
    )
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = (
        2 * (x * y + z * w),
        1 - 2 * (x * x + z * z),
        2 * (y * z - x * w),
    )
    m[..., 2, 0], m[..., 2, 1], m[..., 2, 2] = (
        2 * (x * z - y * w),
        2 * (y * z + x * w),
        1 - 2 * (x * x + y * y),
    )
    return m


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (w >= 0) of rotation matrices ``(..., 3, 3)``."""
    m = np.asarray(m, dtype=float)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], -1)
    best = np.argmax(diag, axis=1)
    if not best.any():  # w the largest component everywhere: that candidate only
        q = normalize(
            np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1], 1 + tr], -1)
        )
        q = np.where(q[:, 3:4] < 0.0, -q, q)
        return q.reshape(shape + (4,))
    # Candidates for each of the four largest components; pick the best conditioned.
    cand = np.stack(
        [
            np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1], 1 + tr], -1),
            np.stack(
                [
                    1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2],
                    m[:, 0, 1] + m[:, 1, 0],
                    m[:, 0, 2] + m[:, 2, 0],
                    m[:, 2, 1] - m[:, 1, 2],
                ],
                -1,
            ),
            np.stack(
                [
                    m[:, 0, 1] + m[:, 1, 0],
                    1 + m[:, 1, 1] - m[:, 0, 0] - m[:, 2, 2],
                    m[:, 1, 2] + m[:, 2, 1],
                    m[:, 0, 2] - m[:, 2, 0],
                ],
                -1,
            ),
            np.stack(
                [
                    m[:, 0, 2] + m[:, 2, 0],
                    m[:, 1, 2] + m[:, 2, 1],
                    1 + m[:, 2, 2] - m[:, 0, 0] - m[:, 1, 1],
                    m[:, 1, 0] - m[:, 0, 1],
                ],
                -1,
            ),
        ],
        axis=1,
    )
    q = normalize(cand[np.arange(len(m)), best])
    q = np.where(q[:, 3:4] < 0.0, -q, q)
    return q.reshape(shape + (4,))


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by quaternions ``q (..., 4)``."""
    return np.einsum("...ij,...j->...i", to_matrix(q), v)


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation from ``q0`` (t=0) to ``q1`` (t=1), shortest arc."""
    q0 = normalize(q0)
    q1 = normalize(q1)
    t = np.asarray(t, dtype=float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    omega = np.arccos(np.clip(dot, -1.0, 1.0))
    so = np.sin(omega)
    lin = so < 1e-8
    w0 = np.where(lin, 1.0 - t, np.sin((1.0 - t) * omega) / np.where(lin, 1.0, so))
    w1 = np.where(lin, t, np.sin(t * omega) / np.where(lin, 1.0, so))
    return normalize(w0 * q0 + w1 * q1)


def make_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` (time) so consecutive quaternions have dot >= 0."""
    q = np.moveaxis(np.array(q, dtype=float), axis, 0)
    for i in range(1, len(q)):
        flip = np.sum(q[i] * q[i - 1], axis=-1) < 0.0
        q[i][flip] *= -1.0
    return np.moveaxis(q, 0, axis)


def from_euler_xyz(angles_deg: np.ndarray) -> np.ndarray:
    """Quaternion of ``R = Rz(c) @ Ry(b) @ Rx(a)`` for angles ``(a, b, c)`` in degrees."""
    a = np.radians(np.asarray(angles_deg, dtype=float))
    ex, ey, ez = np.eye(3)
    qx = from_axis_angle(np.broadcast_to(ex, a.shape), a[..., 0])
    qy = from_axis_angle(np.broadcast_to(ey, a.shape), a[..., 1])
    qz = from_axis_angle(np.broadcast_to(ez, a.shape), a[..., 2])
    return multiply(qz, multiply(qy, qx))


def to_euler_xyz(q: np.ndarray) -> np.ndarray:
    """Angles ``(a, b, c)`` in degrees with ``R = Rz(c) @ Ry(b) @ Rx(a)`` (b in [-90, 90])."""
    m = to_matrix(q)
    b = np.arcsin(np.clip(-m[..., 2, 0], -1.0, 1.0))
    a = np.arctan2(m[..., 2, 1], m[..., 2, 2])
    c = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    return np.degrees(np.stack([a, b, c], axis=-1))


def angle_between(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angle in radians of the rotation taking ``q0`` to ``q1``."""
    d = np.abs(np.sum(normalize(q0) * normalize(q1), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))
