"""Planning automatic snakes on the model's silhouette: which segments, which
long side, which points (pure numpy; see :mod:`fauna_usd.autosnakes`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..kinematics import Model, to_local
from ..projection import ImagePlane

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
    from ..kinematics import ellipsoid_world, forward_kinematics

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
    from ..kinematics import ellipsoid_world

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
