"""Robust point weights (Tukey's biweight, Huber) with a per-group scale.

The one implementation of the solver's robust weights: :class:`_GroupedScale`
holds the index tables of a grouping (built once per solve),
:func:`robust_weights` is its one-shot form.
"""

from __future__ import annotations

import numpy as np

#: Default cut-off multiples of the robust sigma (95 % Gaussian efficiency).
_DEFAULT_K = {"tukey": 4.685, "huber": 1.345}
#: Median absolute residual to Gaussian sigma.
_MAD_TO_SIGMA = 1.4826


def robust_weights(
    residuals: np.ndarray,
    groups: np.ndarray,
    *,
    mode: str | None,
    k: float | None = None,
    min_scale: float = 0.0,
    min_points: int = 4,
    active: np.ndarray | None = None,
) -> np.ndarray:
    """Robust weights in [0, 1] of residuals, with a scale per group.

    Parameters
    ----------
    residuals : ndarray, shape (P,)
        Non-negative residuals ``|P - A^pw|``, world units.
    groups : ndarray of int, shape (P,)
        Group of each point (the solver: its anchor segment).
    mode : {"tukey", "huber", None}
        Tukey's biweight ``(1 - (r/c)^2)^2`` (0 beyond ``c``), Huber's
        ``min(1, c/r)``, or None (all weights 1).
    k : float, optional
        Cut-off ``c = k * max(sigma, min_scale)`` in multiples of the
        group's ``sigma = 1.4826 * median(residuals)``; default 4.685
        (Tukey) or 1.345 (Huber).
    min_scale : float
        Floor of sigma, world units.
    min_points : int
        Groups with fewer (active) points use the median of all active points.
    active : ndarray of bool, shape (P,), optional
        Points that enter the scale estimate (default all; the solver passes
        the points with a positive caller weight), so a hidden point cannot
        change how the visible ones are weighted.

    Returns
    -------
    ndarray, shape (P,)
        Weights; inactive points get 1 (the caller's weight 0 keeps them out).

    See Also
    --------
    SolveOptions : the solver's ``robust`` options.
    """
    r = np.asarray(residuals, dtype=float)
    if mode is None or len(r) == 0:
        return np.ones_like(r)
    groups = np.asarray(groups)
    active = np.ones(len(r), bool) if active is None else np.asarray(active, bool)
    return _GroupedScale(groups, active, min_points).weights(r, mode=mode, k=k, min_scale=min_scale)


def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D array of finite values, without its per-call overhead (the same
    value: the middle element, or the mean ``(a + b) / 2`` of the middle two)."""
    s = np.sort(a)
    m = len(s) // 2
    return s[m] if len(s) % 2 else (s[m - 1] + s[m]) / 2.0


class _GroupedScale:
    """Per-group medians of residuals for the robust scale, index tables built once.

    The definition of :func:`robust_weights` (``active`` points only, groups of
    fewer than ``min_points`` use the median of all active points). The
    residuals are gathered into a padded ``(groups, largest group)`` table and
    sorted along its rows, so no pass sorts every point by group.

    Parameters
    ----------
    groups : ndarray of int, shape (P,)
    active : ndarray of bool, shape (P,)
    min_points : int
    """

    def __init__(self, groups: np.ndarray, active: np.ndarray, min_points: int):
        self.idx = np.flatnonzero(active)
        _, inv, counts = np.unique(groups[self.idx], return_inverse=True, return_counts=True)
        self.inv = inv.reshape(-1)
        order = np.argsort(self.inv, kind="stable")
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        col = np.empty(len(order), dtype=int)
        col[order] = np.arange(len(order)) - starts[self.inv[order]]
        self.table = np.full((len(counts), counts.max() if len(counts) else 0), len(self.idx))
        self.table[self.inv, col] = np.arange(len(self.idx))
        rows = np.arange(len(counts))
        self.lo = (rows, (counts - 1) // 2)
        self.hi = (rows, counts // 2)
        self.small = counts < min_points
        self.any_small = bool(self.small.any())
        self.all_active = len(self.idx) == len(groups)  # then idx is arange(P)
        # The active residuals and, last, the padding (inf) the table points to.
        self._padded = np.empty(len(self.idx) + 1)
        self._padded[-1] = np.inf

    def weights(self, r: np.ndarray, *, mode: str | None, k: float | None, min_scale: float) -> np.ndarray:
        """Robust weights ``(P,)`` of residuals ``r (P,)`` (world units): 1 for
        inactive points; ``mode``, ``k``, ``min_scale`` as in :func:`robust_weights`."""
        if mode is None or len(self.idx) == 0:
            return np.ones(len(r))
        ra = r if self.all_active else r[self.idx]
        padded = self._padded.copy()  # (a copy: the tables are shared by solves on threads)
        padded[:-1] = ra
        vals = padded[self.table]
        vals.sort(axis=1)
        med = 0.5 * (vals[self.lo] + vals[self.hi])
        if self.any_small:
            med[self.small] = _median(ra)
        k = _DEFAULT_K[mode] if k is None else k
        c = k * np.maximum(_MAD_TO_SIGMA * med, min_scale)[self.inv]
        u = ra / np.where(c > 0, c, np.inf)
        if mode == "tukey":
            w = np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)
        else:
            w = np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-300))
        if self.all_active:
            return w
        out = np.ones(len(r))
        out[self.idx] = w
        return out
