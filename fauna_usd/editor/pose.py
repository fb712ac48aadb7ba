"""Posing on the plate (the paper's interactive key posing, section 3.3), numpy only: turn a
segment in the image plane or out of it, flip its side, move the root.

Pixels are plate pixels (x right, y down, origin at the top-left corner); world is
Y up, Z toward the viewer; rotations are quaternions (x, y, z, w), each segment's
frame in its parent's frame, the root translation relative to its rest offset
(the solver's convention, :func:`fauna_usd.kinematics.forward_kinematics`).
"""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..errors import InputError
from ..kinematics import Hierarchy, forward_kinematics
from ..projection import ImagePlane

#: A segment whose axis projects shorter than this (pixels) has no usable in-plane direction.
MIN_PROJECTED_PIXELS = 1.0
#: A segment whose axis leaves the plate by less than this (sine of the angle, 0.006 degrees:
#: a keyed in-plane pose read back from float quaternions) lies in it.
MIN_TILT = 1e-4


def segment_handles(
    hierarchy: Hierarchy, world_rot: np.ndarray, world_pos: np.ndarray, plane: ImagePlane
) -> tuple[np.ndarray, np.ndarray]:
    """Joint and far-end pixels of every segment, ``(N, 2)`` each.

    The far end is the joint plus the segment's longitudinal axis times its length.
    """
    ends = world_pos + np.einsum("nij,nj->ni", world_rot, hierarchy.axes * hierarchy.lengths[:, None])
    return plane.world_to_pixels(world_pos), plane.world_to_pixels(ends)


def turn_in_plane(
    hierarchy: Hierarchy,
    rotations: np.ndarray,
    root_translation: np.ndarray,
    segment: int,
    to_pixel,
    plane: ImagePlane,
) -> np.ndarray:
    """Turn ``segment`` about its joint, about the view axis, so its far end points at ``to_pixel``.

    Only the segment's own rotation changes (its children follow it); its
    out-of-plane angle and twist are kept.

    Returns
    -------
    ndarray (N, 4)
        The new rotations.

    Raises
    ------
    InputError
        ``segment`` out of range, ``to_pixel`` not two finite numbers or on the joint, or
        the segment's axis seen end-on (shorter than :data:`MIN_PROJECTED_PIXELS` on the plate).
    """
    n = len(hierarchy)
    if not 0 <= int(segment) < n:
        raise InputError(f"segment index {segment} is not in 0..{n - 1}")
    to = np.asarray(to_pixel, float).reshape(-1)
    if to.shape != (2,) or not np.all(np.isfinite(to)):
        raise InputError(f"target pixel {to_pixel!r}: expected two finite numbers x, y")
    rotations = np.array(rotations, float)
    wr, wp = forward_kinematics(hierarchy, rotations, root_translation)
    joints, ends = segment_handles(hierarchy, wr, wp, plane)
    s = int(segment)
    d0, d1 = ends[s] - joints[s], to - joints[s]
    if np.hypot(*d0) < MIN_PROJECTED_PIXELS:
        raise InputError(
            f"segment {hierarchy.names[s]} points along the view axis (its axis "
            "projects to under a pixel): no direction in the plate to turn"
        )
    if np.hypot(*d1) < MIN_PROJECTED_PIXELS:
        return rotations
    # Pixels have y down: an angle measured in pixels is the negative of the world angle about +Z.
    angle = -(np.arctan2(d1[1], d1[0]) - np.arctan2(d0[1], d0[0]))
    qz = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(angle))
    return _turn_in_world(hierarchy, rotations, wr, s, qz)


def _turn_in_world(
    hierarchy: Hierarchy, rotations: np.ndarray, wr: np.ndarray, s: int, q_world
) -> np.ndarray:
    """``rotations`` with segment ``s`` turned by the world rotation ``q_world`` about its joint
    (the change expressed in its parent's frame; its children follow it)."""
    p = hierarchy.parents[s]
    q_parent = rot.from_matrix(wr[p]) if p >= 0 else rot.IDENTITY.copy()
    change = rot.multiply(rot.multiply(rot.conjugate(q_parent), q_world), q_parent)
    rotations[s] = rot.normalize(rot.multiply(change, rotations[s]))
    return rotations


def _check_segment(hierarchy: Hierarchy, segment) -> int:
    n = len(hierarchy)
    if not 0 <= int(segment) < n:
        raise InputError(f"segment index {segment} is not in 0..{n - 1}")
    if not hierarchy.lengths[int(segment)] > 0:
        raise InputError(f"segment {hierarchy.names[int(segment)]} has no length: no far end to turn")
    return int(segment)


def _shortest_turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The quaternion of the smallest rotation taking unit vector ``a`` onto unit vector ``b``
    (half a turn about an axis in the plate, across ``a``, when they are opposite)."""
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-12:
        if cos > 0:
            return rot.IDENTITY.copy()
        axis = np.cross(a, [0.0, 0.0, 1.0])  # in the plate, across a
        if np.linalg.norm(axis) < 1e-12:
            axis = np.array([1.0, 0.0, 0.0])  # a along the view axis: any in-plate axis
        return rot.from_axis_angle(axis / np.linalg.norm(axis), np.array(np.pi))
    return rot.from_axis_angle(axis / sin, np.array(np.arctan2(sin, cos)))


def segment_tilts(hierarchy: Hierarchy, world_rot: np.ndarray) -> np.ndarray:
    """Out-of-plane angle of every segment's axis, degrees ``(N,)``: positive when its far
    end is nearer the viewer (+Z) than its joint, 0 in the plate."""
    d = np.einsum("nij,nj->ni", world_rot, hierarchy.axes)
    return np.degrees(np.arcsin(np.clip(d[:, 2] / np.linalg.norm(d, axis=1), -1.0, 1.0)))


def turn_out_of_plane(
    hierarchy: Hierarchy,
    rotations: np.ndarray,
    root_translation: np.ndarray,
    segment: int,
    to_pixel,
    plane: ImagePlane,
    side: int = 0,
) -> np.ndarray:
    """Turn ``segment`` about its joint, in and out of the plate, so its far end projects on ``to_pixel``.

    The segment keeps its length (world units), so a far end dragged nearer the joint than
    the segment's length on the plate (``length / units_per_pixel`` pixels) tilts the
    segment out of the plate by ``arccos(distance / projected length)``; at or beyond that
    length it lies in the plate, pointing at ``to_pixel``. The tilt keeps the side the
    segment is on (``side`` 0: toward the viewer, +Z, when it lies in the plate), or takes
    ``side`` +1 (toward the viewer) or -1 (away). The smallest rotation that moves the
    axis there is applied, so the twist about the axis changes as little as it can.

    Returns
    -------
    ndarray (N, 4)
        The new rotations.

    Raises
    ------
    InputError
        ``segment`` out of range or without length, ``to_pixel`` not two finite numbers.
    """
    s = _check_segment(hierarchy, segment)
    to = np.asarray(to_pixel, float).reshape(-1)
    if to.shape != (2,) or not np.all(np.isfinite(to)):
        raise InputError(f"target pixel {to_pixel!r}: expected two finite numbers x, y")
    rotations = np.array(rotations, float)
    wr, wp = forward_kinematics(hierarchy, rotations, root_translation)
    a = wr[s] @ hierarchy.axes[s]
    a = a / np.linalg.norm(a)
    joint = plane.world_to_pixels(wp[s])
    # Pixels have y down; world Y is up.
    v = np.array([to[0] - joint[0], joint[1] - to[1]]) * plane.units_per_pixel / hierarchy.lengths[s]
    r = float(np.hypot(*v))
    if r >= 1.0:
        b = np.array([v[0] / r, v[1] / r, 0.0])
    else:
        sign = float(np.sign(side)) or (-1.0 if a[2] < 0 else 1.0)
        b = np.array([v[0], v[1], sign * np.sqrt(1.0 - r * r)])
    return _turn_in_world(hierarchy, rotations, wr, s, _shortest_turn(a, b))


def flip_side(
    hierarchy: Hierarchy, rotations: np.ndarray, root_translation: np.ndarray, segment: int
) -> np.ndarray:
    """Mirror ``segment``'s out-of-plane turn through the plate: its axis ``(x, y, z)`` becomes
    ``(x, y, -z)`` (same far-end pixel, the other side of its joint in depth).

    Raises
    ------
    InputError
        ``segment`` out of range, or its axis lies in the plate (no side to flip).
    """
    s = _check_segment(hierarchy, segment)
    rotations = np.array(rotations, float)
    wr, _ = forward_kinematics(hierarchy, rotations, root_translation)
    a = wr[s] @ hierarchy.axes[s]
    a = a / np.linalg.norm(a)
    if abs(a[2]) < MIN_TILT:
        raise InputError(
            f"segment {hierarchy.names[s]} lies in the plate: no out-of-plane turn to flip "
            "(shift-drag its end nearer its joint to tilt it first)"
        )
    return _turn_in_world(hierarchy, rotations, wr, s, _shortest_turn(a, a * [1.0, 1.0, -1.0]))


def move_root(hierarchy: Hierarchy, root_translation: np.ndarray, to_pixel, plane: ImagePlane) -> np.ndarray:
    """Root translation that puts the root joint on ``to_pixel`` (its depth kept)."""
    to = np.asarray(to_pixel, float).reshape(-1)
    if to.shape != (2,) or not np.all(np.isfinite(to)):
        raise InputError(f"target pixel {to_pixel!r}: expected two finite numbers x, y")
    joint = hierarchy.rest_offsets[0] + np.asarray(root_translation, float)
    w = plane.pixels_to_world(to, z=joint[2])
    return w - hierarchy.rest_offsets[0]
