"""Automatic snake placement on segment silhouette edges (paper sections 3.2, 3.4).

A user places an fsnake along a visible edge of a body part and anchors it to
that part. This module does the same from a posed model: for each selected
segment it lays one snake along one long side of the segment's projected
silhouette, keeping only points that lie on a *visible* edge in the
segment-ID image of the anatomy (the segment's own pixels border the
background or another segment there), and designates the segment as the
anchor segment of every point.

Geometry (world X right, Y up, Z toward the viewer; pixels x right, y down):

* The segment's longitudinal axis, from its joint ``O`` to ``O + R axis L``,
  projects to the image line ``P0 -> P1``; ``d`` is its unit direction and
  ``n = (-d_y, d_x)`` its normal in pixels. ``side = +1`` walks along ``+n``,
  ``-1`` along ``-n``.
* Point ``i`` sits at fraction ``t_i`` of the axis (``span`` of the length,
  away from the joints where neighbouring ellipsoids overlap), on the
  boundary of the union of the segment's own ellipsoids, found by walking
  from the axis point along ``side * n`` in ``step`` pixel increments until
  the walk leaves every own ellipsoid (an exact inside test of the
  projected ellipsoid, independent of any render).
* A point is on a visible edge when the segment-ID image shows the segment
  itself just inside the boundary and anything else (background ``-1`` or
  another segment) just outside (``probe`` pixels either side).

The same :class:`SnakePlan` (segment, side, fractions) gives the same
physical places at other poses (:func:`place_points`), so point ``i`` of a
snake means the same spot on the body in every user frame.

Planning is pure numpy. :func:`place_snakes` authors plans in a shot and
:func:`auto_snakes` is ``fauna-usd snake-auto``; they reach the stage layer
(:mod:`fauna_usd.stage`) and the visibility (:mod:`fauna_usd.occlusion`)
through imports inside them, so importing this module loads neither.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .kinematics import Model, forward_kinematics, interpolate_pose, to_local
from .projection import ImagePlane

#: Default spacing of snake points along the segment, pixels (8-15 px keeps a
#: snake dense enough to follow a limb edge and sparse enough to stay cheap).
DEFAULT_SPACING = 10.0
#: Default fraction of the segment axis the snake spans (the ends overlap the
#: neighbouring segments' ellipsoids at the joints).
DEFAULT_SPAN = (0.15, 0.85)
#: Default smallest segment length, as a fraction of the model's rest height
#: (largest extent of the rest-pose anatomy), for the automatic selection.
DEFAULT_MIN_LENGTH_FRACTION = 0.07
#: Default smallest number of visible edge points for a snake to be kept.
DEFAULT_MIN_POINTS = 3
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
class SnakePlan:
    """Where one automatic snake sits on its segment.

    Attributes
    ----------
    segment : int
        Segment index (the designated anchor segment of every point).
    side : int
        ``+1`` or ``-1``: which long side of the projected segment (see module notes).
    fractions : ndarray, shape (P,)
        Positions of the points along the segment axis, 0 (joint) .. 1 (tip).
    """

    segment: int
    side: int
    fractions: np.ndarray


def model_height(model: Model) -> float:
    """Largest extent of the rest-pose joints and ellipsoid centres, world units."""
    from .kinematics import ellipsoid_world, forward_kinematics

    h = model.hierarchy
    t, r = h.rest_pose()
    wr, wp = forward_kinematics(h, r, t)
    c, _ = ellipsoid_world(model, wr, wp)
    pts = np.concatenate([wp, c]) if len(c) else wp
    return float(np.max(pts.max(axis=0) - pts.min(axis=0)))


def default_segments(model: Model, *, min_length_fraction: float = DEFAULT_MIN_LENGTH_FRACTION) -> list:
    """Segments worth a snake: those that carry an ellipsoid along their axis and
    are longer than ``min_length_fraction`` of :func:`model_height`.

    Returns segment indices, longest first.
    """
    h = model.hierarchy
    limit = min_length_fraction * model_height(model)
    has_geo = np.zeros(len(h), bool)
    has_geo[np.unique(model.anatomy.segments)] = True
    idx = [i for i in range(len(h)) if has_geo[i] and h.lengths[i] > limit]
    return sorted(idx, key=lambda i: -h.lengths[i])


def _axis_ends(model, world_rot, world_pos, seg):
    """World joint ``O`` and tip ``O + R axis L`` (3,) of segment ``seg``'s axis, world units."""
    h = model.hierarchy
    o = world_pos[seg]
    tip = o + world_rot[seg] @ (h.axes[seg] * h.lengths[seg])
    return o, tip


def _axis_pixels(model, world_rot, world_pos, plane, seg):
    o, tip = _axis_ends(model, world_rot, world_pos, seg)
    p0, p1 = plane.world_to_pixels(np.stack([o, tip]))
    return o, tip, p0, p1


def _inside_own(model, world_rot, world_pos, plane, seg, px):
    """Whether pixel positions ``(..., 2)`` fall inside the projection of any
    ellipsoid of segment ``seg`` (orthographic along Z)."""
    from .kinematics import ellipsoid_world

    a = model.anatomy
    e = np.flatnonzero(a.segments == seg)
    if not len(e):
        return np.zeros(px.shape[:-1], bool)
    centers, axes = ellipsoid_world(model, world_rot, world_pos)
    xy = plane.pixels_to_world(px)[..., :2]  # (..., 2)
    inside = np.zeros(px.shape[:-1], bool)
    for k in e:  # a segment has one or a few ellipsoids
        m_inv = np.linalg.inv(axes[k] * a.radii[k][None, :])  # world -> unit sphere
        # the unit-sphere point of (x, y, z = centre z); the min over z below does not depend on it
        v = np.einsum("ij,...j->...i", m_inv[:, :2], xy - centers[k][:2])
        w = m_inv[:, 2]  # d/dz of the unit-sphere point
        # min over z of |v + z w|^2 = |v|^2 - (v.w)^2 / |w|^2
        d2 = np.sum(v * v, axis=-1) - np.einsum("...i,i->...", v, w) ** 2 / (w @ w)
        inside |= d2 <= 1.0
    return inside


def edge_points(
    model: Model,
    world_rot: np.ndarray,
    world_pos: np.ndarray,
    plane: ImagePlane,
    plan: SnakePlan,
    *,
    step: float = 0.25,
) -> np.ndarray:
    """Pixel positions ``(P, 2)`` of a plan's points at a pose (the silhouette edge).

    Parameters
    ----------
    step : float
        Walk increment along the normal, pixels (the edge is found to this precision).

    Returns NaN rows where the axis point itself is outside the segment's
    ellipsoids (a segment with no ellipsoid along its axis).
    """
    seg = plan.segment
    _, _, p0, p1 = _axis_pixels(model, world_rot, world_pos, plane, seg)
    d = p1 - p0
    ln = np.linalg.norm(d)
    if ln < 1e-9:
        return np.full((len(plan.fractions), 2), np.nan)
    d = d / ln
    n = np.array([-d[1], d[0]]) * plan.side
    a = model.anatomy
    reach = 2.0 * float(a.radii[a.segments == seg].max(initial=0.0)) / plane.units_per_pixel + 2.0
    steps = np.arange(0.0, reach + step, step)
    base = p0 + np.outer(plan.fractions, p1 - p0)  # (P, 2)
    walk = base[:, None, :] + steps[None, :, None] * n  # (P, S, 2)
    inside = _inside_own(model, world_rot, world_pos, plane, seg, walk)
    ok = inside[:, 0]
    # first sample outside after the start (the start is inside when ok)
    out_idx = np.argmax(~inside[:, 1:], axis=1) + 1
    never_out = inside[:, 1:].all(axis=1)
    dist = np.where(never_out, steps[-1], steps[out_idx] - 0.5 * step)
    pts = base + dist[:, None] * n
    pts[~ok] = np.nan
    return pts


def visible_on_edge(
    segment_image: np.ndarray,
    plan: SnakePlan,
    points: np.ndarray,
    model: Model,
    world_rot,
    world_pos,
    plane: ImagePlane,
    *,
    probe: float = 1.5,
) -> np.ndarray:
    """Which points ``(P, 2)`` lie on a visible edge of their segment in ``segment_image``.

    ``probe`` pixels inside along the walk (at most half the way back to the
    axis, for thin segments) the image must show the segment, ``probe`` pixels
    outside anything else (background or another segment).
    """
    seg = plan.segment
    _, _, p0, p1 = _axis_pixels(model, world_rot, world_pos, plane, seg)
    d = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9)
    n = np.array([-d[1], d[0]]) * plan.side
    hgt, wid = segment_image.shape

    def sample(p):
        ij = np.floor(p).astype(int)
        good = (
            np.all(np.isfinite(p), axis=1)
            & (ij[:, 0] >= 0)
            & (ij[:, 0] < wid)
            & (ij[:, 1] >= 0)
            & (ij[:, 1] < hgt)
        )
        out = np.full(len(p), -2, int)
        out[good] = segment_image[ij[good, 1], ij[good, 0]]
        return out, good

    # Thin segments: probe inside no deeper than half the way back to the axis.
    base = p0 + np.outer(plan.fractions, p1 - p0)
    with np.errstate(invalid="ignore"):
        depth = np.clip(0.5 * ((points - base) @ n), 0.25, probe)
        inner, g1 = sample(points - depth[:, None] * n)
        outer, g2 = sample(points + probe * n)
    return g1 & g2 & (inner == seg) & (outer != seg)


def plan_snakes(
    model: Model,
    world_rot: np.ndarray,
    world_pos: np.ndarray,
    plane: ImagePlane,
    segment_image: np.ndarray,
    *,
    segments=None,
    max_snakes: int | None = None,
    spacing: float = DEFAULT_SPACING,
    span: tuple = DEFAULT_SPAN,
    min_points: int = DEFAULT_MIN_POINTS,
    min_length_fraction: float = DEFAULT_MIN_LENGTH_FRACTION,
) -> list:
    """Choose automatic snakes at a pose (an anchor frame).

    Parameters
    ----------
    model : Model
    world_rot, world_pos : ndarray
        The pose as world frames (:func:`fauna_usd.kinematics.forward_kinematics`).
    plane : ImagePlane
    segment_image : ndarray of int, shape (H, W)
        Front segment per pixel, -1 for none
        (:meth:`fauna_usd.occlusion.VisibilityRenderer.segment_image` or
        :func:`fauna_usd.occlusion.analytic_segment_image`).
    segments : sequence of int or str, optional
        Segments to try, in priority order; default :func:`default_segments`.
    max_snakes : int, optional
        Keep at most this many snakes (the first in priority order).
    spacing : float
        Point spacing along the segment, pixels (default :data:`DEFAULT_SPACING`).
    span : (float, float)
        Fractions of the segment axis the points span (default :data:`DEFAULT_SPAN`).
    min_points : int
        Snakes with fewer visible edge points are dropped (default 3).
    min_length_fraction : float
        For the default selection, see :func:`default_segments`.

    Returns
    -------
    list of (SnakePlan, ndarray (P, 2))
        Candidate points: ``max(2 * min_points - 1, round(L_px / spacing) + 1)``
        evenly over ``span`` of the segment's projected length ``L_px``.
        Per kept snake its plan (only the visible points' fractions) and the
        points in pixels at this pose. Of the two long sides, the one with more
        visible edge points is taken (``+1`` on a tie).
    """
    h = model.hierarchy
    segment_image = np.asarray(segment_image)
    if segment_image.shape != (plane.height, plane.width):
        raise InputError(
            f"segment image is {segment_image.shape[1]}x{segment_image.shape[0]}, "
            f"expected the plate's {plane.width}x{plane.height}"
        )
    if not spacing > 0:
        raise InputError(f"spacing must be positive pixels, got {spacing}")
    if not 0.0 <= span[0] < span[1] <= 1.0:
        raise InputError(f"span must be fractions 0 <= a < b <= 1, got {span}")
    if segments is None:
        segs = default_segments(model, min_length_fraction=min_length_fraction)
    else:
        segs = [h.index(s) if isinstance(s, str) else int(s) for s in segments]
        for s in segs:
            if not 0 <= s < len(h):
                raise InputError(f"segment index {s} outside 0..{len(h) - 1}")
    out = []
    for s in segs:
        if max_snakes is not None and len(out) >= max_snakes:
            break
        _, _, p0, p1 = _axis_pixels(model, world_rot, world_pos, plane, s)
        plen = np.linalg.norm(p1 - p0) * (span[1] - span[0])
        # at least 2 * min_points - 1 candidates, so a snake on a short or partly
        # hidden segment still keeps min_points
        count = max(2 * min_points - 1, int(round(plen / spacing)) + 1)
        fr = np.linspace(span[0], span[1], count)
        best = None
        for side in (1, -1):
            plan = SnakePlan(s, side, fr)
            pts = edge_points(model, world_rot, world_pos, plane, plan)
            vis = visible_on_edge(segment_image, plan, pts, model, world_rot, world_pos, plane)
            if best is None or vis.sum() > best[2].sum():
                best = (plan, pts, vis)
        plan, pts, vis = best
        if vis.sum() >= min_points:
            out.append((SnakePlan(s, plan.side, fr[vis]), pts[vis]))
    return out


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
    from .contours import forces as F
    from .contours.params import SnakeParams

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
    from .contours.params import SnakeParams
    from .contours.snap import snap_to_edges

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


def place_points(
    model: Model, world_rot: np.ndarray, world_pos: np.ndarray, plane: ImagePlane, plan: SnakePlan
) -> np.ndarray:
    """Points ``(P, 2)`` of ``plan`` at another pose: the same places on the body.

    Points are on the segment's silhouette whether or not another part hides
    them there (a user placing points on a partly hidden limb guesses its edge).
    """
    return edge_points(model, world_rot, world_pos, plane, plan)


def designated_anchors(
    model: Model,
    world_rot: np.ndarray,
    world_pos: np.ndarray,
    plane: ImagePlane,
    points_xy: np.ndarray,
    segment: int,
) -> np.ndarray:
    """Anchors of contour points designated to ``segment`` (section 3.4).

    The anchor takes its point's world X and Y; its Z is that of the nearest
    location (in the image plane) on the segment's longitudinal axis; it is
    returned in the segment's frame, world units, shape ``(P, 3)``.
    """
    o, tip = _axis_ends(model, world_rot, world_pos, segment)
    p = plane.pixels_to_world(np.asarray(points_xy, float))
    d = tip - o
    dd = d[0] ** 2 + d[1] ** 2
    t = np.zeros(len(p)) if dd < 1e-18 else np.clip(((p[:, :2] - o[:2]) @ d[:2]) / dd, 0.0, 1.0)
    p[:, 2] = o[2] + t * d[2]
    return to_local(world_rot, world_pos, np.full(len(p), segment), p)


def place_snakes(
    shot,
    layer_name: str,
    poses: dict,
    *,
    anchor_frames,
    segments=None,
    max_snakes=None,
    settings=None,
    edges: EdgeSearch | None = None,
    body=None,
    to_plate=None,
) -> list:
    """Plan snakes at the first anchor frame and author them in the shot's layer ``layer_name``.

    Parameters
    ----------
    shot : fauna_usd.stage.shot.Shot
    layer_name : str
        "setup" or "corrections" (the caller saves it).
    poses : dict
        ``{frame: (world_rot (N, 3, 3), world_pos (N, 3))}``, segment frames in
        world (world units) of the shot's model, of every frame that gets user points.
    anchor_frames : list of int
        Frames (among ``poses``) where the snakes are anchored; the first plans them.
    settings : dict, optional
        Per segment name fsnake switches ``{"translate": bool, "in_plane": bool,
        "out_of_plane": bool}``; default: the snake on the most proximal
        segment (fewest joints from the root) translates, all rotate in the
        image plane, none out of it.
    edges : EdgeSearch, optional
        Move the points of the first anchor frame from the model's outline
        onto the image's edge of the subject and snap them
        (:func:`find_image_edge`); points that find none are left out, and
        the snakes get ``fauna:insideSide`` (the model's side) and
        ``fauna:weight:side``. Default: on the model's outline (synthetic
        shots, whose images are the model's).

    Returns
    -------
    list of str
        Names of the snakes written (one per segment, named after it).
    """
    from .occlusion import make_visibility
    from .stage.snakes import clear_for_new_count, set_snake_params
    from .stage.synth_io import set_anchors, write_snake_frame

    settings = settings or {}
    model, plane = shot.model, shot.plane
    bmodel, bposes = body if body is not None else (model, poses)
    h = model.hierarchy
    f0 = anchor_frames[0]
    wr0, wp0 = bposes[f0]
    vis = make_visibility(bmodel, plane)
    try:
        seg_img = vis.segment_image(wr0, wp0)
        plans = plan_snakes(bmodel, wr0, wp0, plane, seg_img, segments=segments, max_snakes=max_snakes)
    finally:
        vis.close()
    if edges is not None:
        plans = _on_image_edges(edges, model, wr0, wp0, plane, plans, DEFAULT_MIN_POINTS)
    depth = h.depths()
    proximal = min((p.segment for p, _ in plans), key=lambda s: depth[s], default=None)
    layer = shot.layer(layer_name)
    written = []
    with shot.editing(layer_name):
        for plan, pts0 in plans:
            sname = h.names[plan.segment]
            opts = {"translate": plan.segment == proximal, "in_plane": True, "out_of_plane": False}
            opts.update(settings.get(sname, {}))
            clear_for_new_count(shot.stage, layer, sname, len(pts0))
            for f, (wr, wp) in sorted(poses.items()):
                bwr, bwp = bposes[f]
                pts = pts0 if f == f0 else place_points(bmodel, bwr, bwp, plane, plan)
                if not np.all(np.isfinite(pts)):
                    continue  # foreshortened here: a user would place no points
                if to_plate is not None:
                    pts = to_plate(pts, bwr, bwp, plan.segment)
                pts = np.clip(pts, 0.0, [plane.width, plane.height])
                write_snake_frame(shot, layer, sname, f, pts, segment=sname, switches=opts)
                if edges is not None:
                    set_snake_params(
                        layer, sname, side=edges.side_weight, inside_side="left" if plan.side > 0 else "right"
                    )
                if f in anchor_frames:
                    anc = designated_anchors(model, wr, wp, plane, pts, plan.segment)
                    set_anchors(layer, sname, f, np.full(len(pts), h.index(sname)), anc, h.names)
            written.append(sname)
    return written


def keyed_pose(shot, frame: int):
    """World frames ``(world_rot, world_pos)`` of the shot's key poses interpolated at ``frame``."""
    from .stage.keys import read_key_poses

    model = shot.model
    rk, tk = read_key_poses(shot.stage, shot.segment_paths)
    if not rk and tk is None:
        raise InputError(
            f"{shot.root_path}: the shot has no key poses; key a pose at frame {frame} first (fauna-usd key)"
        )
    rest = model.hierarchy.rest_offsets[0]
    tkeys = None if tk is None else (tk[0], tk[1] - rest)
    trans, rots = interpolate_pose(model.hierarchy, rk, tkeys, [frame])
    wr, wp = forward_kinematics(model.hierarchy, rots[0], trans[0])
    return wr, wp


def auto_snakes(
    shot_path,
    frame: int,
    *,
    segments=None,
    max_snakes: int | None = None,
    layer: str = "setup",
    band: float | None = DEFAULT_BAND,
    side_weight: float = DEFAULT_SIDE_WEIGHT,
) -> list:
    """``fauna-usd snake-auto``: snakes on the visible edges of the keyed pose at ``frame``.

    User points and anchors (designated segment = the snake's segment) are
    written at ``frame`` into ``layer`` ("setup" or "corrections"); a snake
    named after its segment is replaced there. With ``band`` (pixels; None:
    stay on the model's outline) each point is moved to the subject's image
    edge found within ``band`` px along its normal and snapped with the side
    term of weight ``side_weight`` (:class:`EdgeSearch`); points that find no
    edge are left out. Returns the snake names.
    """
    from .prep import prepare
    from .stage.shot import Shot
    from .stage.snakes import prep_settings

    if layer not in ("setup", "corrections"):
        raise InputError(f"--layer must be setup or corrections, got {layer!r}")
    if band is not None and not (np.isfinite(band) and band > 0):
        raise InputError(f"--band: got {band!r}, expected a positive width in pixels")
    if not (np.isfinite(side_weight) and 0.0 <= side_weight <= 1.0):
        raise InputError(f"--side-weight: got {side_weight!r}, expected 0 <= weight <= 1")
    shot = Shot.open(shot_path)
    f = shot.check_frame(frame)
    wr, wp = keyed_pose(shot, f)
    edges = None
    if band is not None:
        prepared = prepare(shot.read_frame(f), prep_settings(shot.plate_prim))
        edges = EdgeSearch(prepared, band=float(band), side_weight=float(side_weight))
    names = place_snakes(
        shot, layer, {f: (wr, wp)}, anchor_frames=[f], segments=segments, max_snakes=max_snakes, edges=edges
    )
    shot.save(layer)
    return names
