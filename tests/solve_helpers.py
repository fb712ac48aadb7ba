"""Shared helpers of the solver tests: known poses, synthetic contours, angle read-outs."""

from __future__ import annotations

import numpy as np

from fauna_usd import rotations as rot
from fauna_usd.anchoring import make_anchors
from fauna_usd.kinematics import Hierarchy, forward_kinematics


def figure1(influence=("own", "own", "own"), chains=("", "arm", "arm"), **kw) -> Hierarchy:
    """A three-segment chain like the paper's Figure 1 (a root, b, c), metres."""
    return Hierarchy(
        names=("a", "b", "c"),
        parents=(-1, 0, 1),
        rest_offsets=((0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (0.4, 0.0, 0.0)),
        axes=((1, 0, 0), (1, 0, 0), (1, 0, 0)),
        lengths=(0.5, 0.4, 0.3),
        chains=chains,
        influence=influence,
        **kw,
    )


def human(influence=None):
    """The built-in human's hierarchy (every segment's influence set to ``influence`` when
    given) and its base pose: the feet point along +Z at rest (no projected axis), so
    they are keyed 60 degrees down. Returns ``(hierarchy, base rotations (N, 4))``."""
    import dataclasses

    from fauna_usd.models import builtin_model

    h = builtin_model("human").hierarchy
    if influence:
        h = dataclasses.replace(h, influence=(influence,) * len(h), _index=None)
    base = np.tile(rot.IDENTITY, (len(h), 1))
    for f in ("footL", "footR"):
        base[h.index(f)] = rot.from_axis_angle([1, 0, 0], np.radians(60))
    return h, base


def axis_angles(hierarchy, rotations, translation):
    """Per segment, in-plane direction and elevation (degrees) of the world longitudinal axis."""
    wr, _ = forward_kinematics(hierarchy, rotations, translation)
    L = np.einsum("nij,nj->ni", wr, hierarchy.axes)
    inplane = np.degrees(np.arctan2(L[:, 1], L[:, 0]))
    elev = np.degrees(np.arcsin(np.clip(L[:, 2], -1, 1)))
    return inplane, elev


def angle_diff(a, b):
    """Wrapped difference of angles in degrees."""
    return (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0


def direction_gap(hierarchy, a, b):
    """Largest differences (degrees) between two solves' axis directions over the
    segments: ``(in-plane, out-of-plane)``; ``a`` and ``b`` are SolveResults."""
    az_a, el_a = axis_angles(hierarchy, a.rotations, a.root_translation)
    az_b, el_b = axis_angles(hierarchy, b.rotations, b.root_translation)
    return float(np.abs(angle_diff(az_a, az_b)).max()), float(np.abs(el_a - el_b).max())


def move_pose(hierarchy, rotations, translation, shift, theta_deg, phi_deg):
    """A second pose: root shift, then per segment (root outward) an in-plane turn
    about world Z through its joint, then an out-of-plane turn about the axis
    perpendicular to the projected longitudinal axis and world Z (radians in, quats out)."""
    q = np.array(rotations, float)
    tr = np.asarray(translation, float) + np.asarray(shift, float)
    for i in range(len(hierarchy)):
        for kind, ang in (("in", theta_deg[i]), ("out", phi_deg[i])):
            if ang == 0:
                continue
            wr, _ = forward_kinematics(hierarchy, q, tr)
            if kind == "in":
                axis = np.array([0.0, 0.0, 1.0])
            else:
                L = wr[i] @ hierarchy.axes[i]
                e = L[:2] / np.hypot(L[0], L[1])
                axis = np.array([-e[1], e[0], 0.0])
            q[i] = rot.multiply(q[i], rot.from_axis_angle(wr[i].T @ axis, np.radians(ang)))
    return q, tr


def contour_points(
    hierarchy, rotations, translation, *, per_segment=6, half_width=0.05, segments=None, return_owner=False
):
    """Contour points on both sides of each segment's projected axis (world X, Y)."""
    wr, wp = forward_kinematics(hierarchy, rotations, translation)
    pts, owner = [], []
    segs = range(len(hierarchy)) if segments is None else segments
    for s in segs:
        if hierarchy.lengths[s] <= 0:
            continue
        L = wr[s] @ hierarchy.axes[s]
        d = L[:2] * hierarchy.lengths[s]
        nrm = np.hypot(*d)
        if nrm < 1e-6:
            continue
        perp = np.array([-d[1], d[0]]) / nrm
        t = np.linspace(0.25, 0.95, per_segment)
        side = np.where(np.arange(per_segment) % 2 == 0, 1.0, -1.0)
        pts.append(wp[s, :2] + t[:, None] * d + (side * half_width)[:, None] * perp)
        owner.append(np.full(per_segment, s))
    if return_owner:
        return np.concatenate(pts), np.concatenate(owner)
    return np.concatenate(pts)


def anchored_problem(hierarchy, q1, t1, q2, t2, *, designated=None, **kw):
    """Anchors made at pose 1 and their projections under pose 2 (exact targets).

    ``designated="owner"`` anchors each point to the segment it was drawn along."""
    wr1, wp1 = forward_kinematics(hierarchy, q1, t1)
    pts, owner = contour_points(hierarchy, q1, t1, return_owner=True, **kw)
    if isinstance(designated, str) and designated == "owner":
        designated = owner
    seg, loc = make_anchors(hierarchy, wr1, wp1, pts, designated=designated)
    wr2, wp2 = forward_kinematics(hierarchy, q2, t2)
    target = (np.einsum("pij,pj->pi", wr2[seg], loc) + wp2[seg])[:, :2]
    return seg, loc, pts, target


def _turn(wr_i, axis_world, angle_deg):
    """Local quaternion factor turning a segment with world frame wr_i about a world axis."""
    return rot.from_axis_angle(wr_i.T @ axis_world, np.radians(angle_deg))


def pose_from_directions(hierarchy, base_rotations, translation, azimuth, elevation):
    """Pose whose segments' world longitudinal axes have the given azimuth (in-plane
    direction) and elevation (out of the plate), degrees. Root outward, each segment
    keeps its base local rotation carried by its parent, then is turned about world Z
    to the azimuth and about Z x (projected axis) to the elevation."""
    q = np.array(base_rotations, float)
    ez = np.array([0.0, 0.0, 1.0])
    for i in range(len(hierarchy)):
        wr, _ = forward_kinematics(hierarchy, q, translation)
        L = wr[i] @ hierarchy.axes[i]
        az = np.degrees(np.arctan2(L[1], L[0]))
        q[i] = rot.multiply(q[i], _turn(wr[i], ez, azimuth[i] - az))
        wr, _ = forward_kinematics(hierarchy, q, translation)
        L = wr[i] @ hierarchy.axes[i]
        e = L[:2] / np.hypot(L[0], L[1])
        el = np.degrees(np.arcsin(np.clip(L[2], -1, 1)))
        q[i] = rot.multiply(q[i], _turn(wr[i], np.array([-e[1], e[0], 0.0]), el - elevation[i]))
    return q


def random_problem(hierarchy, rng, *, base=None, shift=0.1, max_in=30.0, max_out=20.0, elev=(30.0, 45.0)):
    """Pose 1 with every segment 30-45 degrees out of the plate, pose 2 turned from it
    by up to ``max_in`` degrees in the plate and ``max_out`` out of it, root shifted."""
    n = len(hierarchy)
    base = np.tile(rot.IDENTITY, (n, 1)) if base is None else base
    t1 = np.zeros(3)
    az1 = rng.uniform(-180, 180, n)
    el1 = rng.choice([-1.0, 1.0], n) * rng.uniform(*elev, n)
    q1 = pose_from_directions(hierarchy, base, t1, az1, el1)
    az2 = az1 + rng.uniform(-max_in, max_in, n)
    el2 = el1 + rng.uniform(-max_out, max_out, n)
    t2 = t1 + np.append(rng.uniform(-shift, shift, 2), 0.0)
    q2 = pose_from_directions(hierarchy, q1, t2, az2, el2)
    return q1, t1, q2, t2


def tracking_sequence(
    hierarchy, rng, frames, *, base=None, noise=0.0, step_in=3.0, step_out=2.0, shift=0.01, min_elev=15.0
):
    """A tracked shot: anchors made at a random first pose, then ``frames`` frames of
    small motion (per segment up to ``step_in`` degrees in the plate and ``step_out``
    out of it, the root up to ``shift`` world units), segments kept at least
    ``min_elev`` degrees off the plate (elevations within +-60).

    Returns ``(seg, loc, q0, t0, frames)`` with ``frames`` a list of
    ``(q_true, t_true, targets)``, targets with Gaussian noise of ``noise`` world units.
    """
    n = len(hierarchy)
    q0, t0, _, _ = random_problem(hierarchy, rng, base=base)
    seg, loc, _, _ = anchored_problem(hierarchy, q0, t0, q0, t0, designated="owner")
    q, t, out = q0, t0, []
    for _ in range(frames):
        az, el = axis_angles(hierarchy, q, t)
        el_new = np.clip(el + rng.uniform(-step_out, step_out, n), -60, 60)
        el_new = np.where(np.abs(el_new) < min_elev, el, el_new)  # stay off the plate
        t = t + np.append(rng.uniform(-shift, shift, 2), 0.0)
        q = pose_from_directions(hierarchy, q, t, az + rng.uniform(-step_in, step_in, n), el_new)
        wr, wp = forward_kinematics(hierarchy, q, t)
        tgt = (np.einsum("pij,pj->pi", wr[seg], loc) + wp[seg])[:, :2]
        out.append((q, t, tgt + rng.normal(0.0, noise, tgt.shape)))
    return seg, loc, q0, t0, out
