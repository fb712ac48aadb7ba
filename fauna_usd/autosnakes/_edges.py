"""Moving a plan's model-outline points onto the subject's edge in the image
(:class:`EdgeSearch`, :func:`find_image_edge`; see :mod:`fauna_usd.autosnakes`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import Model
from ..projection import ImagePlane
from ._plan import SnakePlan, _axis_pixels

#: Default half-width of the band searched along each point's normal for the
#: subject's image edge, pixels: how far a keyed model's outline may be from
#: the image outline (a hand-keyed pose and rough proportions: 10-25 px at
#: 500 px plates).
DEFAULT_BAND = 30.0
#: Default smallest side-weighted edge energy (the prepared energy is 1 at the
#: frame's strongest edge) for a point to count as on the subject's edge.
DEFAULT_EDGE_MIN = 0.05
#: Default largest difference, pixels, between a point's found offset and the
#: median offset of its four neighbours: an outline is smooth at the scale of
#: the point spacing, a point that jumps further found another edge.
DEFAULT_MAX_JUMP = 4.0
#: Default weight of the side term for the snap after the search (and
#: authored as ``fauna:weight:side`` on the snakes placed on image edges).
DEFAULT_SIDE_WEIGHT = 1.0


@dataclass(frozen=True)
class EdgeSearch:
    """How ``snake auto`` moves model-outline points onto the image's edge.

    Attributes
    ----------
    prepared : fauna_usd.prep.Prepared
        The prepared frame of the anchor frame.
    band : float
        Half-width of the search along each point's normal, pixels
        (:data:`DEFAULT_BAND`).
    edge_min : float
        :data:`DEFAULT_EDGE_MIN`.
    max_jump : float
        :data:`DEFAULT_MAX_JUMP`, pixels.
    side_weight : float
        Side-term weight of the snap after the search (:data:`DEFAULT_SIDE_WEIGHT`).
    params : SnakeParams or None
        Other snap settings (side width and sigma); default :class:`SnakeParams`.
    step : float
        Sampling step along the normal, pixels.
    """

    prepared: object
    band: float = DEFAULT_BAND
    edge_min: float = DEFAULT_EDGE_MIN
    max_jump: float = DEFAULT_MAX_JUMP
    side_weight: float = DEFAULT_SIDE_WEIGHT
    params: object = None
    step: float = 0.5


def find_image_edge(
    search: EdgeSearch,
    model: Model,
    world_rot,
    world_pos,
    plane: ImagePlane,
    plan: SnakePlan,
    points: np.ndarray,
):
    """Search along the normals of a plan's model-outline points for the subject's edge.

    The subject's colour at point ``i`` is learned on the body by the model:
    the strip from the segment's axis point halfway to the outline point (its
    mean and spread, :func:`fauna_usd.contours.forces.side_colours`). Along the
    outward normal ``n`` (the walk direction of :func:`edge_points`), from
    ``-band`` (inside, but not beyond the axis) to ``+band`` pixels, each
    candidate scores its prepared edge energy times the side match
    (:func:`fauna_usd.contours.forces.side_match` with ``outside="unlike"``:
    the inside strip like the subject, the outside strip unlike it, the image
    gradient across the snake). The best candidate is kept when it scores at
    least ``edge_min`` and its offset is within ``max_jump`` of the median
    offset of its neighbours.

    Returns
    -------
    points : ndarray (P, 2)
        Moved points, pixels (NaN rows where nothing was found).
    found : ndarray (P,) bool
    """
    from ..contours import forces as F
    from ..contours.params import SnakeParams

    prep = search.prepared
    params = search.params or SnakeParams()
    pts = np.asarray(points, float)
    seg = plan.segment
    _, _, p0, p1 = _axis_pixels(model, world_rot, world_pos, plane, seg)
    d = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9)
    n = np.array([-d[1], d[0]]) * plan.side  # outward
    base = p0 + np.outer(plan.fractions, p1 - p0)  # axis points
    depth = np.maximum((pts - base) @ n, 0.0)  # axis to outline, pixels
    k = len(pts)
    # The subject's colour per point: the body strip between the axis and halfway out.
    frac = np.linspace(0.0, 0.5, 6)
    body = base[:, None, :] + (frac[None, :, None] * depth[:, None, None]) * n
    row = np.clip(np.floor(body[..., 1]).astype(int), 0, prep.shape[0] - 1)
    col = np.clip(np.floor(body[..., 0]).astype(int), 0, prep.shape[1] - 1)
    c = F.colour_features(prep, row, col)  # (P, 6, 3)
    m_in = c.mean(axis=1)
    spread = np.sqrt(np.mean(np.sum((c - m_in[:, None]) ** 2, axis=-1), axis=1))
    means = np.stack([m_in, m_in], axis=1)  # side 0: inward (the subject)
    spreads = np.stack([spread, spread], axis=1)
    offsets = np.arange(-search.band, search.band + 1e-9, search.step)
    cand = pts[:, None, :] + offsets[None, :, None] * n  # (P, M, 2)
    inward = np.broadcast_to(-n, (k, 2))  # side 0 = along -n = inside
    match = F.side_match(
        prep,
        cand,
        inward,
        means,
        spreads,
        np.zeros(k, int),
        width=params.side_width,
        sigma=params.side_sigma,
        outside="unlike",
    )
    energy, _ = F.bilinear_gradient(prep.energy, cand.reshape(-1, 2))
    score = energy.reshape(k, -1) * match
    score[offsets[None, :] <= -depth[:, None] + 1.0] = 0.0  # not past the axis
    hw, hh = prep.shape[1], prep.shape[0]
    off_plate = (cand[..., 0] < 0) | (cand[..., 0] > hw) | (cand[..., 1] < 0) | (cand[..., 1] > hh)
    score[off_plate] = 0.0
    best = np.argmax(score, axis=1)
    found = (score[np.arange(k), best] >= search.edge_min) & np.all(np.isfinite(pts), axis=1)
    t = offsets[best]
    if found.sum() >= 3:
        idx = np.flatnonzero(found)
        med = np.array([np.median(t[idx[max(0, j - 2) : j + 3]]) for j in range(len(idx))])
        found[idx[np.abs(t[idx] - med) > search.max_jump]] = False
    moved = pts + t[:, None] * n
    moved[~found] = np.nan
    return moved, found


def _on_image_edges(search: EdgeSearch, model, wr, wp, plane, plans, min_points):
    """Plans and points moved onto the image edges and snapped (side-aware); points
    with no edge are left out, snakes left with fewer than ``min_points`` dropped."""
    from ..contours.params import SnakeParams
    from ..contours.snap import snap_to_edges

    base = search.params or SnakeParams()
    params = SnakeParams(**{**base.__dict__, "side": search.side_weight})
    out = []
    for plan, pts in plans:
        moved, found = find_image_edge(search, model, wr, wp, plane, plan, pts)
        if found.sum() < min_points:
            continue
        plan = SnakePlan(plan.segment, plan.side, plan.fractions[found])
        # The inside is against the outward walk: along the polyline normals when side = -1.
        snapped = snap_to_edges(moved[found], search.prepared, params, inside=-plan.side)
        out.append((plan, np.clip(snapped, 0.0, [plane.width, plane.height])))
    return out
