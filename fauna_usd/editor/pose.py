"""Posing in the image plane (the paper's interactive key posing, section 3.3), numpy only.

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
    p = hierarchy.parents[s]
    q_parent = rot.from_matrix(wr[p]) if p >= 0 else rot.IDENTITY.copy()
    change = rot.multiply(rot.multiply(rot.conjugate(q_parent), qz), q_parent)
    rotations[s] = rot.normalize(rot.multiply(change, rotations[s]))
    return rotations


def move_root(hierarchy: Hierarchy, root_translation: np.ndarray, to_pixel, plane: ImagePlane) -> np.ndarray:
    """Root translation that puts the root joint on ``to_pixel`` (its depth kept)."""
    to = np.asarray(to_pixel, float).reshape(-1)
    if to.shape != (2,) or not np.all(np.isfinite(to)):
        raise InputError(f"target pixel {to_pixel!r}: expected two finite numbers x, y")
    joint = hierarchy.rest_offsets[0] + np.asarray(root_translation, float)
    w = plane.pixels_to_world(to, z=joint[2])
    return w - hierarchy.rest_offsets[0]
