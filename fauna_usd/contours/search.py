"""Finding the subject's edge again along the snake's normals (beyond the paper).

Snapping (section 3.2) climbs the edge energy one pixel an iteration from
where the carried points start: a point the carry put a few pixels off the
edge, on a patch with no edge (a blue screen, the inside of a black
costume) or beside a stronger background edge stays there or climbs the
wrong edge. Before snapping, :func:`search_along_normals` looks along each
point's normal within a band for the place whose edge looks like the
subject's: the edge energy times the side match
(:func:`fauna_usd.contours.forces.side_match`: the inside like the learned
subject, the outside like the learned background or unlike the subject, the
image gradient across the snake). The offsets of all points of a snake are
chosen together by dynamic programming (Amini et al. 1990's discrete active
contour): the sum of the scores minus a smoothness cost on the offset
differences of neighbouring points, so that a snake moves onto one edge as a
whole and a single point does not jump to a neighbouring structure.

Points are image pixels (x right, y down, origin at the top-left corner of
the top-left pixel), arrays ``(K, 2)``. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from . import forces as F
from .params import Reference, SnakeParams, polyline_normals

__all__ = [
    "SEARCH_FOUND",
    "SEARCH_SMOOTH",
    "SEARCH_STEP",
    "keep_spacing",
    "search_along_normals",
    "search_frame",
    "search_snakes",
]

#: Cost of a difference of one point spacing between the offsets of two
#: neighbouring points, in units of the strongest edge's score (1): a snake
#: bends away from a straight move only for edges that much stronger.
SEARCH_SMOOTH = 2.0
#: Score (edge energy, 1 at the frame's strongest edge, times the side match)
#: within one point spacing of the carried point at which the point counts as
#: still on the subject's edge and is not searched further (the confidence's
#: :data:`fauna_usd.contours.confidence.EDGE_HALF`).
SEARCH_FOUND = 0.05
#: Sampling step of the offsets along the normal, pixels.
SEARCH_STEP = 0.5


def _spacing(reference: Reference, points: np.ndarray) -> float:
    """The snake's point spacing, pixels: the median reference edge length."""
    ref = np.asarray(reference.lengths, float)
    med = np.median(ref) if len(ref) else 0.0
    if med > 0:
        return float(med)
    d = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return float(np.median(d)) if len(d) else 0.0


def search_along_normals(
    points,
    prepared,
    params: SnakeParams,
    reference: Reference,
    *,
    visible=None,
    step: float = SEARCH_STEP,
    smooth: float = SEARCH_SMOOTH,
) -> tuple[np.ndarray, np.ndarray]:
    """Move one snake's points along their normals onto the subject's edge.

    Parameters
    ----------
    points : ndarray (K, 2)
        The carried points, pixels.
    prepared : fauna_usd.prep.Prepared
        The frame (edge energy, colours).
    params : SnakeParams
        ``search`` (the band's half-width in point spacings; 0: no search),
        ``side_sigma``.
    reference : Reference
        Its learned sides (``reference.sides``); without them nothing moves.
    visible : ndarray (K,) bool, optional
        Hidden points get no score (they follow their neighbours' offsets).
    step : float, keyword-only
        Offset sampling step, pixels (:data:`SEARCH_STEP`).
    smooth : float, keyword-only
        :data:`SEARCH_SMOOTH`: the cost of a neighbour offset difference of
        one point spacing (the cost grows with its square).

    Returns
    -------
    points : ndarray (K, 2)
        Moved points, pixels (kept on the plate).
    score : ndarray (K,)
        The edge score (energy times side match, 0..1) where each point went.
    """
    return search_snakes([points], prepared, [params], [reference], [visible], step=step, smooth=smooth)[0]


def _band(pts, params, reference, step):
    """The offsets along the normals a snake is searched at, or None (no search)."""
    sd = reference.sides
    k = len(pts)
    if params.search <= 0 or sd is None or sd.means.shape[0] != k or k < 2:
        return None
    spacing = _spacing(reference, pts)
    if not (np.isfinite(spacing) and spacing > 1e-6):  # coincident points: no scale to search at
        return None
    band = params.search * spacing
    return spacing, np.arange(-band, band + 1e-9, step)


def search_snakes(
    points_list,
    prepared,
    params_list,
    references,
    visible_list=None,
    *,
    step: float = SEARCH_STEP,
    smooth: float = SEARCH_SMOOTH,
) -> list:
    """:func:`search_along_normals` for several snakes, their candidates scored together.

    The edge energy and side match of all snakes' candidates are sampled in
    one call each (the same numbers as snake by snake); the offsets are then
    chosen per snake. Returns a list of ``(points, score)`` as
    :func:`search_along_normals` does.
    """
    vis = visible_list if visible_list is not None else [None] * len(points_list)
    pts_list = [np.asarray(p, float) for p in points_list]
    setups, cands, rows = [], [], []
    for pts, prm, ref in zip(pts_list, params_list, references):
        band = _band(pts, prm, ref, step)
        setups.append(band)
        if band is None:
            continue
        n = polyline_normals(pts)
        cand = pts[:, None, :] + band[1][None, :, None] * n[:, None, :]  # (K, M, 2)
        setups[-1] = (*band, n, cand)
        cands.append(cand)
        rows.append((n, ref.sides, prm.side_sigma, len(band[1])))
    scores = iter(_scores(prepared, cands, rows) if cands else [])
    out = []
    h, w = prepared.energy.shape
    for pts, band, v in zip(pts_list, setups, vis):
        k = len(pts)
        if band is None:
            out.append((pts.copy(), np.zeros(k)))
            continue
        spacing, offs, n, cand = band
        score = next(scores)
        score[(cand[..., 0] < 0) | (cand[..., 0] > w) | (cand[..., 1] < 0) | (cand[..., 1] > h)] = 0.0
        if v is not None:
            score[~np.asarray(v, bool)] = 0.0
        idx = _choose(score, offs, spacing, smooth)
        t = offs[idx]
        moved = np.clip(pts + t[:, None] * n, 0.0, [w, h])
        out.append((moved, score[np.arange(k), idx]))
    return out


def _scores(prepared, cands, rows):
    """Edge energy times side match of every snake's candidates ``(K_s, M_s, 2)``,
    sampled for all snakes at once (one call per strip width)."""
    flat = np.concatenate([c.reshape(-1, 2) for c in cands])
    e, _ = F.bilinear_gradient(prepared.energy, flat)
    e = np.clip(e, 0.0, None)
    reps = [m for *_, m in rows]
    nrm = np.concatenate([np.repeat(n, m, axis=0) for (n, *_), m in zip(rows, reps)])
    means = np.concatenate([np.repeat(sd.means, m, axis=0) for (_, sd, *_), m in zip(rows, reps)])
    spreads = np.concatenate([np.repeat(sd.spreads, m, axis=0) for (_, sd, *_), m in zip(rows, reps)])
    inside = np.concatenate([np.full(len(c) * m, r[1].inside) for c, r, m in zip(cands, rows, reps)])
    sigma = np.concatenate([np.full(len(c) * m, r[2], float) for c, r, m in zip(cands, rows, reps)])
    width = np.concatenate([np.full(len(c) * m, r[1].width, float) for c, r, m in zip(cands, rows, reps)])
    match = np.empty(len(flat))
    for wd in np.unique(width):
        s = width == wd
        match[s] = F.side_match(
            prepared,
            flat[s][:, None, :],
            nrm[s],
            means[s],
            spreads[s],
            inside[s],
            width=float(wd),
            sigma=sigma[s],
        )[:, 0]
    score = e * match
    ends = np.cumsum([0] + [c.shape[0] * c.shape[1] for c in cands])
    return [score[a:b].reshape(c.shape[:2]) for a, b, c in zip(ends[:-1], ends[1:], cands)]


def _choose(score, offs, spacing, smooth):
    """Index into ``offs`` of each point's chosen offset (dynamic programming)."""
    k = len(score)
    # Re-acquisition, not re-placement: a point that is already on an edge like the
    # subject's (a score of at least SEARCH_FOUND within one spacing) keeps to it;
    # only the points the carry left off any such edge look over the whole band.
    near = np.abs(offs) <= spacing
    found = score[:, near].max(axis=1) >= SEARCH_FOUND
    score[np.outer(found, ~near)] = -np.inf
    pair = -(smooth / spacing**2) * (offs[:, None] - offs[None, :]) ** 2  # (previous, current)
    # Laid out (current, previous): the best previous offset of each current one is an
    # argmax along rows (the same first maximum as along the columns of (previous, current),
    # without numpy's copy of a column-wise reduction).
    pair_t = np.ascontiguousarray(pair.T)
    acc = score[0].copy()
    back = np.zeros((k, len(offs)), np.intp)
    cols = np.arange(len(offs))
    for i in range(1, k):
        tot_t = acc[None, :] + pair_t
        back[i] = tot_t.argmax(axis=1)
        acc = tot_t[cols, back[i]] + score[i]
    idx = np.zeros(k, np.intp)
    # Ties (no edge anywhere): the offset nearest zero, so a snake with no evidence stays.
    best = np.flatnonzero(acc >= acc.max() - 1e-12)
    idx[-1] = best[np.argmin(np.abs(offs[best]))]
    for i in range(k - 1, 0, -1):
        idx[i - 1] = back[i, idx[i]]
    return idx


def search_frame(points_list, prepared, params_list, references, visible_list=None) -> list:
    """:func:`search_along_normals` for every snake of a frame (list of (K_s, 2))."""
    return [p for p, _ in search_snakes(points_list, prepared, params_list, references, visible_list)]


def keep_spacing(points, reference: Reference) -> np.ndarray:
    """Slide a snake's points along its own polyline back to the reference spacing
    (:func:`fauna_usd.contours.snap.snap_frame` does it to the carried points first).

    The paper's length force (3.2.2) pulls on the edges between points, but
    along a smooth edge the intensity force does not hold a point in place, so
    points slide along the contour and bunch (and leave parts of it bare).
    This puts point ``i`` at arc length ``S * c_i / C`` of the polyline through
    the snapped points, where ``c_i`` is the cumulative reference edge length
    up to point ``i``, ``C`` its total and ``S`` the polyline's length: the
    reference's spacing ratios at the present length (so a snake that grows or
    shrinks with its subject keeps its shape along the edge). The ends stay.

    Parameters
    ----------
    points : ndarray (K, 2)
        Snapped points, pixels.
    reference : Reference
        Edge lengths ``reference.lengths`` (K - 1,), pixels.

    Returns
    -------
    ndarray (K, 2)
        Pixels; the points unchanged when either length is zero.
    """
    q = np.asarray(points, float)
    ref = np.asarray(reference.lengths, float)
    if len(q) < 3 or len(ref) != len(q) - 1:
        return q.copy()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    c = np.concatenate([[0.0], np.cumsum(ref)])
    if not (s[-1] > 1e-9 and c[-1] > 1e-9):
        return q.copy()
    t = c * (s[-1] / c[-1])
    return np.stack([np.interp(t, s, q[:, 0]), np.interp(t, s, q[:, 1])], axis=1)
