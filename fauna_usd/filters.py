"""Filtering of motion curves (paper section 4), pure numpy.

The paper applies a mean filter to the captured motion curves. Filtering
rotations component by component is only an approximation, so besides the
paper's filter this module filters rotations on the rotation group: each
frame's neighbours are mapped into the tangent space at that frame
(rotation vectors of ``q_t^-1 q_j``, from sign-continuous quaternions),
averaged with the filter's weights and mapped back. Translations are
filtered per component. Curves are ``(T, ...)`` arrays over frames; the
window shrinks at the ends of the shot (no padding values are invented).
"""

from __future__ import annotations

import numpy as np

from . import rotations as rot
from .errors import InputError


def _check_frames(values: np.ndarray, name: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.ndim < 2 or len(values) == 0:
        raise InputError(f"{name} must be an array of shape (frames, ...), got {values.shape}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{name} holds NaN or infinite values")
    return values


def mean_weights(width: int) -> np.ndarray:
    """Box weights of odd ``width`` frames (the paper's mean filter)."""
    if width < 1 or width % 2 == 0:
        raise InputError(f"mean filter width must be a positive odd number of frames, got {width}")
    return np.ones(width) / width


def gaussian_weights(sigma: float) -> np.ndarray:
    """Gaussian weights with standard deviation ``sigma`` frames, truncated at 3 sigma."""
    if not sigma > 0:
        raise InputError(f"gaussian sigma must be positive (frames), got {sigma}")
    r = max(1, int(np.ceil(3.0 * sigma)))
    x = np.arange(-r, r + 1)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    return w / w.sum()


def savgol_weights(width: int, order: int) -> np.ndarray:
    """Savitzky-Golay smoothing weights (centre value of a least-squares polynomial fit)."""
    if width < 3 or width % 2 == 0 or not 0 <= order < width:
        raise InputError(
            f"Savitzky-Golay needs an odd width >= 3 and order < width, got width={width} order={order}"
        )
    r = width // 2
    x = np.arange(-r, r + 1, dtype=float)
    a = np.vander(x, order + 1, increasing=True)
    return np.linalg.pinv(a)[0]


def _windows(n: int, weights: np.ndarray):
    """Per frame: neighbour indices and their weights.

    Near the ends the window shrinks symmetrically (the central part of the
    kernel, renormalised), so straight lines pass unchanged everywhere; a
    kernel with negative weights (Savitzky-Golay) falls back to a box there.
    """
    r = len(weights) // 2
    for t in range(n):
        k = min(r, t, n - 1 - t)
        idx = np.arange(t - k, t + k + 1)
        w = weights[r - k : r + k + 1]
        if k < r and np.any(weights < 0):
            w = np.ones(len(idx))
        yield t, idx, w / w.sum()


def filter_translations(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Filter a ``(T, ...)`` curve per component with ``weights`` (odd length)."""
    values = _check_frames(values, "translations")
    out = np.empty_like(values)
    for t, idx, w in _windows(len(values), np.asarray(weights, float)):
        out[t] = np.tensordot(w, values[idx], axes=(0, 0))
    return out


def filter_rotations(quats: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Filter ``(T, ..., 4)`` quaternion curves on the rotation group.

    For each frame t: ``q_t' = q_t * exp(sum_j w_j log(q_t^-1 q_j))`` over the
    window, i.e. one Gauss-Newton step of the weighted Karcher mean started
    at ``q_t``. Sign flips in the input do not matter.
    """
    q = rot.make_continuous(rot.normalize(_check_frames(quats, "rotations")), axis=0)
    out = np.empty_like(q)
    for t, idx, w in _windows(len(q), np.asarray(weights, float)):
        rel = rot.multiply(rot.conjugate(q[t])[None], q[idx])
        mean_rv = np.tensordot(w, rot.to_rotvec(rel), axes=(0, 0))
        out[t] = rot.multiply(q[t], rot.from_rotvec(mean_rv))
    return rot.make_continuous(rot.normalize(out), axis=0)


def filter_rotations_componentwise(quats: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The naive alternative: filter sign-continuous quaternion components, renormalise."""
    q = rot.make_continuous(rot.normalize(_check_frames(quats, "rotations")), axis=0)
    return rot.normalize(filter_translations(q, weights))


def make_weights(method: str, *, width: int = 5, sigma: float = 2.0, order: int = 2) -> np.ndarray:
    """Weights for ``method`` in ("mean", "gaussian", "savgol")."""
    if method == "mean":
        return mean_weights(width)
    if method == "gaussian":
        return gaussian_weights(sigma)
    if method == "savgol":
        return savgol_weights(width, order)
    raise InputError(f"unknown filter {method!r}; expected mean, gaussian or savgol")
