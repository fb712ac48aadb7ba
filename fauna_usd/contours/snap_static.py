"""What :func:`fauna_usd.contours.snap.total_force` reads that does not change
during one frame's snap: the snakes' weights, reference shapes and learned
sides gathered into packed arrays (and the side match's per-point targets,
:func:`fauna_usd.contours.forces.side_targets`). Built once per
:func:`fauna_usd.contours.snap.snap_frame` instead of once per iteration; the
forces computed from it are the same numbers. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import forces as F

WEIGHTS = ("intensity", "hue", "gravity", "length", "angle")


def side_on(params_list, references) -> np.ndarray:
    """Per snake: whether the side term acts (weight > 0 and sides learned)."""
    return np.array(
        [
            p.side > 0 and r.sides is not None and r.sides.means.shape[0] == r.n_points
            for p, r in zip(params_list, references)
        ],
        bool,
    )


@dataclass(frozen=True)
class SideGroup:
    """Points of side-term snakes sharing one strip width.

    ``points``: indices into the packed points; ``weight``: their snakes'
    ``side`` weights (N,); ``targets``: :func:`fauna_usd.contours.forces.side_targets`.
    """

    points: np.ndarray
    width: float
    means: np.ndarray
    spreads: np.ndarray
    inside: np.ndarray
    weight: np.ndarray
    sigma: np.ndarray
    targets: tuple


@dataclass(frozen=True)
class SnapStatic:
    """The per-frame constants of the snap (see the module docstring).

    Attributes
    ----------
    weights : dict of str to ndarray (S,)
        Each snake's intensity, hue, gravity, length and angle weights.
    side_points : ndarray (P,) int
        Packed indices of the points the side term acts on.
    groups : list of SideGroup
    hues, ref_angles, ref_lengths, gravity : ndarray
        Concatenated reference hues (N,), angles (T,), lengths (E,) and each
        snake's unit gravity direction (S, 2).
    relative : ndarray (E,) bool
        Edges of snakes in the relative length mode.
    on : dict of str to bool
        Whether any snake has each force's weight (``WEIGHTS``) non-zero.
    plain_points : ndarray (P',) int
        Packed indices of the points outside every side group (their
        intensity force is the plain one).
    point_weights : dict of str to ndarray (N, 1)
        The intensity, hue and gravity weights of each point's snake.
    triplet_weights : ndarray (T,)
        The angle weight of each triplet's snake.
    edge_weights : tuple of ndarray (E,)
        The length weight of each edge's snake, for the absolute and the relative
        mode (0 on the other mode's edges).
    normal_ends : tuple of ndarray (N,) int
        The points :func:`fauna_usd.contours.snap.packed_normals` takes each
        point's tangent between (next or itself, previous or itself).
    """

    weights: dict
    side_points: np.ndarray
    groups: list
    hues: np.ndarray
    ref_angles: np.ndarray
    ref_lengths: np.ndarray
    gravity: np.ndarray
    relative: np.ndarray
    on: dict
    plain_points: np.ndarray
    point_weights: dict
    triplet_weights: np.ndarray
    edge_weights: tuple
    normal_ends: tuple


def normal_ends(offsets: np.ndarray, n: int) -> tuple:
    """The end points of each point's tangent in ``n`` packed points of snakes starting at
    ``offsets`` (``Packed.offsets``): the next and previous points, the point itself at
    a snake's ends (as :func:`fauna_usd.contours.params.polyline_normals`). Two (N,) int."""
    i = np.arange(n)
    first = np.zeros(n, bool)
    first[offsets[:-1]] = True
    last = np.zeros(n, bool)
    last[offsets[1:] - 1] = True
    return np.where(last, i, np.minimum(i + 1, n - 1)), np.where(first, i, i - 1)


def snap_static(packed, prepared, params_list, references) -> SnapStatic:
    """Gather the constants of one frame's snap (``packed`` from
    :func:`fauna_usd.contours.snap.pack`; ``prepared`` is not read)."""
    so = packed.snake_of
    w = {k: np.array([getattr(p, k) for p in params_list], float) for k in WEIGHTS}
    on = side_on(params_list, references)
    idx = np.flatnonzero(on[so])
    groups = []
    if len(idx):
        sub = [references[k].sides for k in np.flatnonzero(on)]
        means = np.concatenate([sd.means for sd in sub])
        spreads = np.concatenate([sd.spreads for sd in sub])
        inside = np.concatenate([np.full(len(sd.means), sd.inside) for sd in sub])
        widths = np.concatenate([np.full(len(sd.means), sd.width) for sd in sub])
        weight = np.array([p.side for p in params_list])[so[idx]]
        sigma = np.array([p.side_sigma for p in params_list])[so[idx]]
        for wd in np.unique(widths):
            m = widths == wd
            groups.append(
                SideGroup(
                    points=idx[m],
                    width=float(wd),
                    means=means[m],
                    spreads=spreads[m],
                    inside=inside[m],
                    weight=weight[m],
                    sigma=sigma[m],
                    targets=F.side_targets(
                        means[m], spreads[m], inside[m], sigma[m], per=4
                    ),  # 4 cell corners
                )
            )
    relative = np.array([p.length_mode == "relative" for p in params_list])[packed.edge_snake]
    ew = w["length"][packed.edge_snake]
    n = len(so)
    in_group = np.zeros(n, bool)
    in_group[idx] = True
    return SnapStatic(
        weights=w,
        side_points=idx,
        groups=groups,
        hues=np.concatenate([r.hues for r in references]),
        ref_angles=np.concatenate([r.angles for r in references]),
        ref_lengths=np.concatenate([r.lengths for r in references]),
        gravity=np.stack([p.gravity_unit for p in params_list]),
        relative=relative,
        on={k: bool(np.any(w[k])) for k in WEIGHTS},
        plain_points=np.flatnonzero(~in_group),
        point_weights={k: w[k][so, None] for k in ("intensity", "hue", "gravity")},
        triplet_weights=w["angle"][packed.triplet_snake],
        edge_weights=(np.where(relative, 0.0, ew), np.where(relative, ew, 0.0)),
        normal_ends=normal_ends(packed.offsets, n),
    )
