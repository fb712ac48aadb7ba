"""Snapping (paper section 3.2): contour points move under a weighted sum of
internal (length, angle) and external (intensity, hue, gravity) forces, at
most one pixel per iteration, the forces recomputed after every move.

:func:`snap_frame` is the one per-frame entry point of the tracker: all
points of all snakes of a frame are concatenated and moved together.
Pixels, x right, y down, origin at the top-left corner of the top-left
pixel. Deterministic (no randomness, fixed iteration order). Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from . import forces as F
from .params import Reference, SnakeParams, check_points, perpendiculars, polyline_normals, row_norms
from .snap_static import normal_ends, side_on, snap_static


@dataclass(frozen=True)
class Packed:
    """Topology of several open polylines concatenated into one point array.

    Attributes
    ----------
    offsets : ndarray (S + 1,)
        Snake s owns points ``offsets[s]:offsets[s + 1]``.
    snake_of : ndarray (N,)
        Snake index of each point.
    edges : ndarray (E, 2)
        Point indices of consecutive points of one snake.
    edge_snake, prev_edge, next_edge : ndarray (E,)
        Snake of each edge; neighbouring edge of the same snake or -1.
    triplets : ndarray (T, 3)
        ``(i - 1, i, i + 1)`` for every interior point.
    triplet_snake : ndarray (T,)
    """

    offsets: np.ndarray
    snake_of: np.ndarray
    edges: np.ndarray
    edge_snake: np.ndarray
    prev_edge: np.ndarray
    next_edge: np.ndarray
    triplets: np.ndarray
    triplet_snake: np.ndarray


def pack(counts) -> Packed:
    """Topology for snakes of ``counts`` points each (every count >= 2)."""
    counts = np.asarray(counts, dtype=np.intp)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)
    n = int(offsets[-1])
    snake_of = np.repeat(np.arange(len(counts)), counts)
    starts = np.arange(n)
    is_edge_start = np.ones(n, bool)
    is_edge_start[offsets[1:] - 1] = False  # last point of each snake
    ea = starts[is_edge_start]
    edges = np.stack([ea, ea + 1], axis=1)
    edge_snake = snake_of[ea]
    e = np.arange(len(edges))
    first_edge = np.zeros(len(edges), bool)
    first_edge[np.searchsorted(ea, offsets[:-1][counts > 1])] = True
    last_edge = np.roll(first_edge, -1)
    if len(edges):
        last_edge[-1] = True
    prev_edge = np.where(first_edge, -1, e - 1)
    next_edge = np.where(last_edge, -1, e + 1)
    interior = ~first_edge  # an edge that is not first: its start point is interior
    mid = ea[interior]
    triplets = np.stack([mid - 1, mid, mid + 1], axis=1) if mid.size else np.zeros((0, 3), np.intp)
    return Packed(
        offsets=offsets,
        snake_of=snake_of,
        edges=edges,
        edge_snake=edge_snake,
        prev_edge=prev_edge,
        next_edge=next_edge,
        triplets=triplets,
        triplet_snake=snake_of[mid] if mid.size else np.zeros(0, np.intp),
    )


def packed_normals(points: np.ndarray, packed: Packed, ends=None) -> np.ndarray:
    """:func:`~fauna_usd.contours.params.polyline_normals` of every snake of ``packed`` (N, 2).

    ``ends``: the tangent's end points per point (``SnapStatic.normal_ends``), made here
    when not given."""
    if ends is None:
        ends = normal_ends(packed.offsets, len(points))
    t = points[ends[0]] - points[ends[1]]
    norm = row_norms(t, keepdims=True)
    t = np.where(norm > 1e-9, t / np.where(norm > 1e-9, norm, 1.0), 0.0)
    return perpendiculars(t)


def prm_search(params, reference) -> bool:
    """Whether :func:`snap_frame` searches the snake's normals first (side term
    on, sides learned for its points, ``search`` > 0)."""
    sd = reference.sides
    return (
        params.search > 0 and params.side > 0 and sd is not None and sd.means.shape[0] == reference.n_points
    )


def side_weights(points_list, prepared, params_list, references, offsets) -> list:
    """Side factor ``1 - w + w * match`` of each snake's points at normal offsets.

    ``offsets`` (M,) pixels along each point's normal; returns per snake an
    ``(K_s, M)`` array (ones where the side term is off). Used by
    :func:`refine_across` and the band search of ``snake auto``.
    """
    on = side_on(params_list, references)
    offsets = np.asarray(offsets, float)
    pts = [np.asarray(p, float) for p in points_list]
    out = [np.ones((len(p), len(offsets))) for p in pts]
    if not np.any(on):
        return out
    ks = np.flatnonzero(on)  # all snakes' points sampled together, one call per strip width
    sds = [references[k].sides for k in ks]
    nrm = [polyline_normals(pts[k]) for k in ks]
    width = np.array([sd.width for sd in sds])
    for wd in np.unique(width):
        sel = [i for i in range(len(ks)) if width[i] == wd]
        n = np.concatenate([nrm[i] for i in sel])
        p = np.concatenate([pts[ks[i]] for i in sel])
        pos = p[:, None, :] + offsets[None, :, None] * n[:, None, :]
        m = F.side_match(
            prepared,
            pos,
            n,
            np.concatenate([sds[i].means for i in sel]),
            np.concatenate([sds[i].spreads for i in sel]),
            np.concatenate([np.full(len(pts[ks[i]]), sds[i].inside) for i in sel]),
            width=float(wd),
            sigma=np.concatenate(
                [np.full(len(pts[ks[i]]), params_list[ks[i]].side_sigma, float) for i in sel]
            ),
        )
        start = 0
        for i in sel:
            k, c = ks[i], len(pts[ks[i]])
            side = params_list[k].side
            out[k] = 1.0 - side + side * m[start : start + c]
            start += c
    return out


def total_force(
    points: np.ndarray,
    packed: Packed,
    prepared,
    params_list,
    references,
    visible: np.ndarray,
    *,
    samples_per_edge: int = 0,
    static=None,
) -> np.ndarray:
    """Weighted sum of the five forces at every point (N, 2), pixels.

    External forces (intensity, hue, gravity) are zero at points that are
    not ``visible``; internal forces (length, angle) act everywhere, so an
    occluded point is still "influenced by the neighboring points" (3.6).
    For snakes with ``side`` > 0 and learned sides (:class:`Reference`
    ``.sides``) the intensity force at the points is
    :func:`fauna_usd.contours.forces.side_intensity_force` (edge samples,
    ``samples_per_edge``, keep the plain energy).
    ``static``: the frame's :func:`~fauna_usd.contours.snap_static.snap_static`
    (built here when not given; :func:`snap_frame` builds it once per frame).
    """
    st = static if static is not None else snap_static(packed, prepared, params_list, references)
    on, pw = st.on, st.point_weights
    total = np.zeros_like(points)
    if on["intensity"]:
        if st.groups and samples_per_edge <= 0:
            # Each side group's points get their side force below: the plain force (a
            # point's own gradient) is needed only at the other points.
            f_int = np.zeros_like(points)
            if len(st.plain_points):
                f_int[st.plain_points] = F.intensity_force(
                    prepared.energy, points[st.plain_points], packed.edges[:0]
                )
        else:
            f_int = F.intensity_force(
                prepared.energy, points, packed.edges, samples_per_edge=samples_per_edge
            )
        if st.groups:
            nrm = packed_normals(points, packed, st.normal_ends)
            for g in st.groups:
                f_side = F.side_intensity_force(
                    prepared,
                    points[g.points],
                    nrm[g.points],
                    g.means,
                    g.spreads,
                    g.inside,
                    weight=g.weight,
                    width=g.width,
                    sigma=g.sigma,
                    targets=g.targets,
                )
                if samples_per_edge > 0:  # keep the edge samples' share of the plain force
                    _, plain = F.bilinear_gradient(prepared.energy, points[g.points])
                    f_side = f_int[g.points] + (f_side - plain)
                f_int[g.points] = f_side
        total += pw["intensity"] * f_int
    if on["hue"]:
        total += pw["hue"] * F.hue_force(prepared.hue, points, st.hues)
    if on["gravity"]:
        total += pw["gravity"] * st.gravity[packed.snake_of]
    total = np.where(visible[:, None], total, 0.0)
    if on["angle"] and len(packed.triplets):
        total += F.angle_force(points, packed.triplets, st.ref_angles, triplet_weights=st.triplet_weights)
    if on["length"] and len(packed.edges):
        rel = st.relative
        absolute, relative = st.edge_weights
        if not rel.all():
            total += F.length_force(
                points, packed.edges, st.ref_lengths, mode="absolute", edge_weights=absolute
            )
        if rel.any():
            total += F.length_force(
                points,
                packed.edges,
                st.ref_lengths,
                mode="relative",
                prev_edge=packed.prev_edge,
                next_edge=packed.next_edge,
                edge_weights=relative,
            )
    return total


def snap_frame(
    points_list,
    prepared,
    params_list,
    references,
    visible_list=None,
    *,
    max_step: float = 1.0,
    tolerance: float = 0.01,
    samples_per_edge: int = 0,
    max_iterations: int | None = None,
    return_iterations: bool = False,
):
    """Snap every snake of one frame (section 3.2).

    First, for every snake with the side term on and learned sides
    (``side`` > 0, ``reference.sides``) and ``search`` > 0, its points move
    along their normals onto the subject's edge found in a band
    (:func:`fauna_usd.contours.search.search_along_normals`, beyond the paper).
    Then each iteration computes all forces at the present positions, clips each
    point's displacement to ``max_step`` pixels, moves the points and keeps
    them on the plate. A snake stops when its largest displacement falls
    below ``tolerance`` or after its ``snap_iterations``. Before all that, a
    snake with ``keep_spacing`` slides its starting points along its polyline
    back to the reference spacing (:func:`fauna_usd.contours.search.keep_spacing`).

    Parameters
    ----------
    points_list : list of ndarray (K_s, 2)
        Initial points of each snake, pixels.
    prepared : fauna_usd.prep.Prepared
        The prepared frame (energy, hue).
    params_list : list of SnakeParams
    references : list of Reference
        Reference shape of each snake (same point counts).
    visible_list : list of ndarray (K_s,) bool, optional
        False for occluded points: they get no external force. Default: all
        visible.
    max_step : float, keyword-only
        Largest move of a point per iteration, pixels (paper: 1).
    tolerance : float, keyword-only
        Convergence threshold on the largest move of a snake, pixels (0.01).
    samples_per_edge : int, keyword-only
        Intensity samples inside every edge (0: at the points only), see
        :func:`fauna_usd.contours.forces.intensity_force`.
    max_iterations : int, optional
        Overrides every snake's ``snap_iterations``.
    return_iterations : bool, keyword-only
        Also return the iteration count of each snake.

    Returns
    -------
    list of ndarray (K_s, 2)
        Snapped points (and, if asked, an int array of iteration counts).

    Raises
    ------
    fauna_usd.errors.InputError
        On mismatched lengths or point counts, or non-finite points.
    """
    s = len(points_list)
    if len(params_list) != s or len(references) != s:
        raise InputError(
            f"snap_frame: {s} snakes but {len(params_list)} parameter sets and {len(references)} references"
        )
    if visible_list is None:
        visible_list = [None] * s
    if len(visible_list) != s:
        raise InputError(f"snap_frame: {s} snakes but {len(visible_list)} visibility masks")
    if not max_step > 0:
        raise InputError(f"snap_frame: max_step must be > 0 pixels, got {max_step}")
    if s == 0:
        return ([], np.zeros(0, int)) if return_iterations else []
    pts, vis = [], []
    for k, (p, ref, v) in enumerate(zip(points_list, references, visible_list)):
        p = check_points(p, what=f"snake {k} points")
        if ref.n_points != len(p) or len(ref.lengths) != len(p) - 1:
            raise InputError(f"snake {k}: {len(p)} points but its reference has {ref.n_points}")
        if v is None:
            v = np.ones(len(p), bool)
        v = np.asarray(v, bool)
        if v.shape != (len(p),):
            raise InputError(f"snake {k}: visibility mask of shape {v.shape}, expected ({len(p)},)")
        its = params_list[k].snap_iterations if max_iterations is None else max_iterations
        if its > 0 and params_list[k].keep_spacing:
            from .search import keep_spacing

            p = keep_spacing(p, ref)
        pts.append(p)
        vis.append(v)
    its = [p.snap_iterations if max_iterations is None else max_iterations for p in params_list]
    look = [k for k in range(s) if its[k] > 0 and prm_search(params_list[k], references[k])]
    if look:  # all snakes' candidates sampled together
        from .search import search_snakes

        found = search_snakes(
            [pts[k] for k in look],
            prepared,
            [params_list[k] for k in look],
            [references[k] for k in look],
            [vis[k] for k in look],
        )
        for k, (p, _) in zip(look, found):
            pts[k] = p
    packed = pack([len(p) for p in pts])
    points = np.concatenate(pts).astype(float)
    visible = np.concatenate(vis)
    h, w = prepared.energy.shape
    limit = np.array(
        [p.snap_iterations if max_iterations is None else max_iterations for p in params_list], int
    )
    iterations = np.zeros(s, int)
    active = limit > 0
    static = snap_static(packed, prepared, params_list, references) if np.any(active) else None
    while active.any():
        step = total_force(
            points,
            packed,
            prepared,
            params_list,
            references,
            visible,
            samples_per_edge=samples_per_edge,
            static=static,
        )
        norm = row_norms(step)
        scale = np.where(norm > max_step, max_step / np.where(norm > 0, norm, 1.0), 1.0)
        step = step * scale[:, None]
        step[~active[packed.snake_of]] = 0.0
        points = points + step
        points[:, 0] = np.clip(points[:, 0], 0.0, w)
        points[:, 1] = np.clip(points[:, 1], 0.0, h)
        moved = np.zeros(s)
        np.maximum.at(moved, packed.snake_of, np.minimum(norm, max_step))
        iterations += active
        active &= (iterations < limit) & (moved >= tolerance)
    out = [points[packed.offsets[k] : packed.offsets[k + 1]].copy() for k in range(s)]
    if not np.all(np.isfinite(points)):  # defensive: the forces guard every division
        raise InputError("snapping produced non-finite points")
    return (out, iterations) if return_iterations else out


def refine_across(
    points_list,
    energy: np.ndarray,
    visible_list=None,
    *,
    reach: float = 1.5,
    step: float = 0.25,
    weights=None,
) -> list:
    """Sub-pixel refinement of snapped points across their snake (beyond the paper).

    The bilinear energy of section 3.2.1 is piecewise bilinear, so its
    maxima sit on the pixel grid and snapped points are quantised to about
    half a pixel across the edge. Each point is moved along its snake's
    normal to the maximum of the energy profile sampled there (every
    ``step`` pixels within ``reach``), refined by a parabola through the
    best sample and its neighbours. Hidden points do not move.

    Parameters
    ----------
    points_list : list of ndarray (K_s, 2)
        Snapped points, pixels.
    energy : ndarray (H, W)
        The edge energy the intensity force climbs (``Prepared.energy``).
    visible_list : list of ndarray (K_s,) bool, optional
    reach, step : float
        Search half-width and sampling step along the normal, pixels.
    weights : callable, optional
        ``weights(points_list, offsets)`` -> per snake ``(K_s, M)`` factors
        of the profile (the side term, :func:`side_weights`).

    Returns
    -------
    list of ndarray (K_s, 2)
    """
    from .forces import bilinear_gradient

    offsets = np.arange(-reach, reach + 1e-9, step)
    out = []
    h, w = energy.shape
    factors = weights(points_list, offsets) if weights is not None else None
    for k, pts in enumerate(points_list):
        pts = np.asarray(pts, float)
        normal = polyline_normals(pts)
        ok = np.any(normal != 0.0, axis=1)
        samples = pts[:, None, :] + offsets[None, :, None] * normal[:, None, :]
        vals = bilinear_gradient(energy, samples.reshape(-1, 2))[0].reshape(len(pts), len(offsets))
        if factors is not None:
            vals = vals * factors[k]
        best = np.argmax(vals, axis=1)
        inner = np.clip(best, 1, len(offsets) - 2)
        rows = np.arange(len(pts))
        y0, y1, y2 = vals[rows, inner - 1], vals[rows, inner], vals[rows, inner + 1]
        denom = y0 - 2 * y1 + y2
        frac = np.where(
            np.abs(denom) > 1e-12, 0.5 * (y0 - y2) / np.where(np.abs(denom) > 1e-12, denom, 1.0), 0.0
        )
        shift = offsets[inner] + np.clip(frac, -0.5, 0.5) * step
        shift = np.where((best == inner) & ok, shift, 0.0)
        if visible_list is not None and visible_list[k] is not None:
            shift = np.where(np.asarray(visible_list[k], bool), shift, 0.0)
        moved = pts + shift[:, None] * normal
        out.append(np.clip(moved, 0.0, [w, h]))
    return out


def snap_to_edges(points: np.ndarray, prepared, params=None, *, reference=None, inside=None) -> np.ndarray:
    """Snap one snake's points to the edges of a frame, sub-pixel (``snake snap``).

    The points are their own reference shape (the internal forces keep it),
    and, when ``params.side`` > 0, their two sides there are the learned
    appearance (:class:`~fauna_usd.contours.params.SideModel`); then
    :func:`snap_frame` and :func:`refine_across`, both side-aware.

    Parameters
    ----------
    points : ndarray (K, 2)
        Pixels.
    prepared : fauna_usd.prep.Prepared
    params : SnakeParams, optional
        Weights (default :class:`SnakeParams`).
    reference : Reference, optional
        Use this reference (e.g. sides learned elsewhere) instead.
    inside : {+1, -1}, optional
        Inside side when learned here (+1 left, -1 right); default
        ``params.inside_side``.
    """

    params = params or SnakeParams()
    pts = check_points(points)
    ref = reference or Reference.from_points(pts, prepared, params=params, inside=inside)
    snapped = snap_frame([pts], prepared, [params], [ref])
    return refine_across(
        snapped, prepared.energy, weights=lambda pl, off: side_weights(pl, prepared, [params], [ref], off)
    )[0]
