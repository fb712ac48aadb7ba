"""The hidden-anchor rule (paper section 3.6) and the interface both visibility methods share.

Definition: an anchor at world point ``A`` on segment ``s`` (``-1``: the world
segment) is hidden iff the front surface (largest world Z; the camera looks
down -Z) along the view ray through the centre of the plate pixel holding A

1. exists (the ray hits the anatomy),
2. belongs to a segment other than ``s`` (with ``adjacent_occlude=False``:
   other than ``s``, its parent and its children), and
3. lies in front of ``A`` (its Z > ``A``'s Z).

Anchors whose pixel lies outside the plate count as visible. World X right,
Y up, Z toward the viewer; pixels x right, y down, origin at the top-left
corner of the top-left pixel; pixel arrays are (column x, row y).
"""

from __future__ import annotations

import numpy as np

from ..errors import FaunaError, InputError
from ..kinematics import Model
from ..projection import ImagePlane


def _check_pose(model: Model, world_rot, world_pos) -> tuple[np.ndarray, np.ndarray]:
    n = len(model.hierarchy)
    wr = np.asarray(world_rot, dtype=float)
    wp = np.asarray(world_pos, dtype=float)
    if wr.shape != (n, 3, 3) or wp.shape != (n, 3):
        raise InputError(
            f"model {model.name!r} has {n} segments: expected world_rot ({n}, 3, 3) "
            f"and world_pos ({n}, 3), got {wr.shape} and {wp.shape}"
        )
    if not (np.all(np.isfinite(wr)) and np.all(np.isfinite(wp))):
        raise InputError(f"the pose of model {model.name!r} holds NaN or infinite values")
    return wr, wp


def _check_anchors(model: Model, anchor_segments, anchor_world) -> tuple[np.ndarray, np.ndarray]:
    seg = np.asarray(anchor_segments)
    pts = np.asarray(anchor_world, dtype=float)
    if seg.ndim != 1 or pts.shape != (len(seg), 3):
        raise InputError(
            f"expected anchor_segments (P,) and anchor_world (P, 3), got {seg.shape} and {pts.shape}"
        )
    if seg.size and not np.issubdtype(seg.dtype, np.integer):
        raise InputError(f"anchor_segments must be integer segment indices, got dtype {seg.dtype}")
    seg = seg.astype(int)
    n = len(model.hierarchy)
    bad = (seg < -1) | (seg >= n)
    if np.any(bad):
        raise InputError(
            f"anchor segment {int(seg[bad][0])} is out of range: model "
            f"{model.name!r} has segments 0..{n - 1}, and -1 is the world"
        )
    if not np.all(np.isfinite(pts)):
        raise InputError("anchor_world holds NaN or infinite positions")
    return seg, pts


def anchor_pixels(plane: ImagePlane, anchor_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plate pixel containing each anchor.

    Parameters
    ----------
    plane : ImagePlane
    anchor_world : ndarray, shape (P, 3)
        World positions, world units (Z ignored).

    Returns
    -------
    pixels : ndarray of int, shape (P, 2)
        ``floor(plane.world_to_pixels(A))`` as (column x, row y); meaningful
        only where ``inside``.
    inside : ndarray of bool, shape (P,)
        Whether that pixel lies on the plate (``0 <= x < width``,
        ``0 <= y < height``).
    """
    px = np.floor(plane.world_to_pixels(np.asarray(anchor_world, dtype=float).reshape(-1, 3)))
    inside = (px[:, 0] >= 0) & (px[:, 0] < plane.width) & (px[:, 1] >= 0) & (px[:, 1] < plane.height)
    pixels = np.where(inside[:, None], px, 0).astype(int)
    return pixels, inside


def hidden_mask(
    front_segment: np.ndarray,
    front_z: np.ndarray,
    anchor_segments: np.ndarray,
    anchor_z: np.ndarray,
    *,
    parents: np.ndarray | None = None,
) -> np.ndarray:
    """The hidden-anchor rule (module notes), from the front surface at each anchor.

    Hidden iff a surface exists (``front_segment >= 0``), it belongs to another
    segment than the anchor's, and it lies in front (``front_z > anchor_z``).
    With ``parents`` (the hierarchy's parent index per segment, -1 for the
    root), the anchor segment's parent and children do not hide it either
    (``adjacent_occlude=False`` in the module notes).
    """
    front_segment = np.asarray(front_segment)
    anchor_segments = np.asarray(anchor_segments)
    hidden = (front_segment >= 0) & (front_segment != anchor_segments) & (front_z > anchor_z)
    if parents is not None:
        parents = np.asarray(parents)
        body = (front_segment >= 0) & (anchor_segments >= 0)
        fs = np.where(body, front_segment, 0)
        sa = np.where(body, anchor_segments, 0)
        adjacent = body & ((parents[sa] == fs) | (parents[fs] == sa))
        hidden &= ~adjacent
    return hidden


class _VisibilityBase:
    """Interface shared by the renderer and its analytic stand-in."""

    method = ""

    def __init__(self, model: Model, plane: ImagePlane, *, adjacent_occlude: bool = True):
        if not isinstance(model, Model):
            raise InputError(f"expected a fauna_usd Model, got {type(model).__name__}")
        if not isinstance(plane, ImagePlane):
            raise InputError(f"expected an ImagePlane, got {type(plane).__name__}")
        self.model = model
        self.plane = plane
        #: Whether a segment's parent and children may hide its anchors (module notes).
        self.adjacent_occlude = bool(adjacent_occlude)
        self._closed = False

    @property
    def _parents(self):
        """``parents`` argument of :func:`hidden_mask` for this visibility."""
        return None if self.adjacent_occlude else self.model.hierarchy.parents

    def _check_open(self):
        if self._closed:
            raise FaunaError(
                f"the {self.method} visibility of model {self.model.name!r} was closed; make a new one"
            )

    def close(self) -> None:
        """Release resources (idempotent)."""
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def segment_image(self, world_rot: np.ndarray, world_pos: np.ndarray) -> np.ndarray:
        """Segment-ID image ``(H, W)`` int32 of the anatomy at a pose (-1: no anatomy)."""
        return self.surface_image(world_rot, world_pos)[0]
