"""Articulated models as arrays: hierarchy, anatomy, forward kinematics, keys.

Pure numpy (paper sections 3.1 and 3.3). A model is a :class:`Hierarchy` of
segments, parents before children, and an :class:`Anatomy` of ellipsoids
attached to segments. A pose is a root translation (world units) and one
unit quaternion ``(x, y, z, w)`` per segment (the segment frame relative to
its parent frame). The segment frame maps to its parent by
``p_parent = R(q) @ p_segment + rest_offset``; for the root, the parent is
the world and the offset is ``rest_offset + root_translation``. World is
Y up, Z toward the viewer (the plate normal).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import rotations as rot
from .errors import InputError

#: Influence modes of a segment (paper section 3.5).
INFLUENCE_MODES = ("own", "chain", "distal")


@dataclass(frozen=True)
class Hierarchy:
    """Segments of an articulated model, parents before children.

    Attributes
    ----------
    names : tuple of str
        Segment names, unique.
    parents : ndarray of int, shape (N,)
        Parent index per segment, -1 for the root (exactly one, index 0).
    rest_offsets : ndarray, shape (N, 3)
        Joint position in the parent frame, world units (root: rest position
        in world).
    axes : ndarray, shape (N, 3)
        Unit longitudinal axis in the segment frame.
    lengths : ndarray, shape (N,)
        Axis lengths, world units.
    chains : tuple of str
        Super-segment name per segment ("" for none).
    influence : tuple of str
        One of :data:`INFLUENCE_MODES` per segment.
    limits_enabled : ndarray of bool, shape (N,)
    limits_min, limits_max : ndarray, shape (N, 3)
        Joint limits, degrees, as :func:`fauna_usd.rotations.to_euler_xyz` angles.
    """

    names: tuple
    parents: np.ndarray
    rest_offsets: np.ndarray
    axes: np.ndarray
    lengths: np.ndarray
    chains: tuple = ()
    influence: tuple = ()
    limits_enabled: np.ndarray = None
    limits_min: np.ndarray = None
    limits_max: np.ndarray = None
    _index: dict = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        n = len(self.names)
        set_ = object.__setattr__
        set_(self, "names", tuple(self.names))
        set_(self, "parents", np.asarray(self.parents, dtype=int).reshape(n))
        set_(self, "rest_offsets", np.asarray(self.rest_offsets, dtype=float).reshape(n, 3))
        axes = np.asarray(self.axes, dtype=float).reshape(n, 3)
        set_(self, "axes", rot.normalize(axes))
        set_(self, "lengths", np.asarray(self.lengths, dtype=float).reshape(n))
        set_(self, "chains", tuple(self.chains) if self.chains else ("",) * n)
        set_(self, "influence", tuple(self.influence) if self.influence else ("own",) * n)
        if self.limits_enabled is None:
            set_(self, "limits_enabled", np.zeros(n, dtype=bool))
        if self.limits_min is None:
            set_(self, "limits_min", np.full((n, 3), -180.0))
        if self.limits_max is None:
            set_(self, "limits_max", np.full((n, 3), 180.0))
        set_(self, "_index", {name: i for i, name in enumerate(self.names)})
        if len(self._index) != n:
            raise InputError(f"segment names are not unique: {self.names}")
        if n == 0 or self.parents[0] != -1 or np.any(self.parents[1:] < 0):
            raise InputError("the hierarchy needs exactly one root, first, with parent -1")
        if np.any(self.parents[1:] >= np.arange(1, n)):
            raise InputError("every segment must come after its parent")
        bad = [m for m in self.influence if m not in INFLUENCE_MODES]
        if bad:
            raise InputError(f"influence {bad[0]!r} is not one of {INFLUENCE_MODES}")

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of segment ``name``; :class:`InputError` lists the valid names."""
        try:
            return self._index[name]
        except KeyError:
            raise InputError(f"unknown segment {name!r}; segments are: {', '.join(self.names)}") from None

    def depths(self) -> np.ndarray:
        """Joints between each segment and the root, ``(N,)`` int (the root: 0)."""
        depth = np.zeros(len(self), dtype=int)
        for i in range(1, len(self)):
            depth[i] = depth[self.parents[i]] + 1
        return depth

    def children(self, i: int) -> np.ndarray:
        """Indices of the direct children of segment ``i``."""
        return np.flatnonzero(self.parents == i)

    def descendants(self, i: int) -> np.ndarray:
        """Indices of segment ``i`` and every segment below it."""
        inside = np.zeros(len(self), dtype=bool)
        inside[i] = True
        for j in range(i + 1, len(self)):
            if self.parents[j] >= 0 and inside[self.parents[j]]:
                inside[j] = True
        return np.flatnonzero(inside)

    def chain_members(self, i: int) -> np.ndarray:
        """Indices of the segments sharing segment ``i``'s super-segment (or just ``i``)."""
        c = self.chains[i]
        if not c:
            return np.array([i])
        return np.array([j for j, cj in enumerate(self.chains) if cj == c])

    def rest_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(root_translation (3,), rotations (N, 4))`` of the rest pose."""
        return np.zeros(3), np.tile(rot.IDENTITY, (len(self), 1))


@dataclass(frozen=True)
class Anatomy:
    """Ellipsoids attached to segments.

    Attributes
    ----------
    segments : ndarray of int, shape (E,)
        Segment index of each ellipsoid.
    centers : ndarray, shape (E, 3)
        Centres in the segment frame, world units.
    radii : ndarray, shape (E, 3)
        Semi-axes along the ellipsoid's own axes, world units.
    orientations : ndarray, shape (E, 4)
        Ellipsoid axes in the segment frame, quaternions (x, y, z, w).
    names : tuple of str
        Ellipsoid prim names.
    """

    segments: np.ndarray
    centers: np.ndarray
    radii: np.ndarray
    orientations: np.ndarray
    names: tuple = ()

    def __post_init__(self):
        e = len(np.atleast_1d(self.segments))
        set_ = object.__setattr__
        set_(self, "segments", np.asarray(self.segments, dtype=int).reshape(e))
        set_(self, "centers", np.asarray(self.centers, dtype=float).reshape(e, 3))
        set_(self, "radii", np.asarray(self.radii, dtype=float).reshape(e, 3))
        set_(self, "orientations", rot.normalize(np.asarray(self.orientations, float).reshape(e, 4)))
        set_(self, "names", tuple(self.names) if self.names else tuple(f"e{i}" for i in range(e)))
        if np.any(self.radii <= 0):
            raise InputError("ellipsoid radii must be positive")

    def __len__(self) -> int:
        return len(self.segments)


@dataclass(frozen=True)
class Model:
    """A creature: its hierarchy, its anatomy and its name."""

    name: str
    hierarchy: Hierarchy
    anatomy: Anatomy


#: Per hierarchy (by ``id``, the entry holding it): its segments depth after depth
#: (:func:`_fk_levels`).
_FK_LEVELS: dict = {}


def _fk_levels(h: Hierarchy) -> tuple:
    """The hierarchy's segments depth after depth, made once per hierarchy (read-only):
    ``(order (N,), inverse (N,), levels)``. ``order`` lists the segments by depth (the
    root first), ``inverse`` is its inverse permutation, and ``levels`` holds for each
    depth below the root ``(start, stop, parents, rest offsets)``: its segments are
    ``order[start:stop]`` and their parents ``order[parents]``. Forward kinematics in that
    order writes each depth into one slice."""
    got = _FK_LEVELS.get(id(h))
    if got is None or got[0] is not h:
        depth = h.depths()
        order = np.argsort(depth, kind="stable")
        inv = np.empty_like(order)
        inv[order] = np.arange(len(order))
        levels = []
        for d in range(1, int(depth.max()) + 1):
            at = np.flatnonzero(depth[order] == d)
            segs = order[at]
            levels.append((int(at[0]), int(at[-1]) + 1, inv[h.parents[segs]], h.rest_offsets[segs]))
        for a in (order, inv):
            a.flags.writeable = False
        if len(_FK_LEVELS) >= 16:
            _FK_LEVELS.clear()
        got = _FK_LEVELS[id(h)] = (h, (order, inv, levels))
    return got[1]


def _fk_by_depth(h: Hierarchy, local: np.ndarray, root_pos: np.ndarray, einsum: bool):
    """World rotations and joints ``(N, 3, 3)``, ``(N, 3)`` from local rotation matrices
    ``(N, 3, 3)`` and the root joint ``(3,)``, depth after depth (the products of a
    segment-by-segment loop, one batched product per depth). The joint offsets are turned
    by ``einsum`` (:func:`forward_kinematics`'s numbers) or by a matrix-vector product."""
    order, inv, levels = _fk_levels(h)
    lb = local[order]
    wr = np.empty_like(lb)
    wp = np.empty((len(lb), 3))
    wr[0], wp[0] = lb[0], root_pos
    for a, b, par, off in levels:
        P = wr[par]
        np.matmul(P, lb[a:b], out=wr[a:b])
        turned = np.einsum("nij,nj->ni", P, off) if einsum else (P @ off[..., None])[..., 0]
        np.add(wp[par], turned, out=wp[a:b])
    return wr[inv], wp[inv]


def forward_kinematics(
    hierarchy: Hierarchy, rotations: np.ndarray, root_translation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World frames of every segment at a pose (vectorised over leading axes).

    Parameters
    ----------
    hierarchy : Hierarchy
    rotations : ndarray, shape (..., N, 4)
        Joint rotations, quaternions (x, y, z, w), segment frame in parent frame.
    root_translation : ndarray, shape (..., 3)
        Root translation added to the root's rest offset, world units.

    Returns
    -------
    world_rot : ndarray, shape (..., N, 3, 3)
        Segment frame to world rotation.
    world_pos : ndarray, shape (..., N, 3)
        Segment origins (joints) in world, world units.
    """
    rotations = np.asarray(rotations, dtype=float)
    root_translation = np.asarray(root_translation, dtype=float)
    n = len(hierarchy)
    if rotations.shape[-2:] != (n, 4):
        raise InputError(f"rotations must have shape (..., {n}, 4), got {rotations.shape}")
    local = rot.to_matrix(rotations)
    batch = rotations.shape[:-2]
    if not batch:  # depth after depth (the same products as segment after segment)
        return _fk_by_depth(hierarchy, local, hierarchy.rest_offsets[0] + root_translation, True)
    world_rot = np.empty(batch + (n, 3, 3))
    world_pos = np.empty(batch + (n, 3))
    world_rot[..., 0, :, :] = local[..., 0, :, :]
    world_pos[..., 0, :] = hierarchy.rest_offsets[0] + root_translation
    for i in range(1, n):
        p = hierarchy.parents[i]
        world_rot[..., i, :, :] = world_rot[..., p, :, :] @ local[..., i, :, :]
        world_pos[..., i, :] = world_pos[..., p, :] + np.einsum(
            "...ij,j->...i", world_rot[..., p, :, :], hierarchy.rest_offsets[i]
        )
    return world_rot, world_pos


def to_world(
    world_rot: np.ndarray, world_pos: np.ndarray, segments: np.ndarray, local_points: np.ndarray
) -> np.ndarray:
    """World positions of points given in their segments' frames.

    Parameters
    ----------
    world_rot, world_pos : ndarray
        Output of :func:`forward_kinematics` (no batch axes).
    segments : ndarray of int, shape (P,)
    local_points : ndarray, shape (P, 3)
        Positions in the frames of ``segments``, world units.
    """
    segments = np.asarray(segments, dtype=int)
    return np.einsum("pij,pj->pi", world_rot[segments], local_points) + world_pos[segments]


def to_local(
    world_rot: np.ndarray, world_pos: np.ndarray, segments: np.ndarray, world_points: np.ndarray
) -> np.ndarray:
    """Inverse of :func:`to_world`: world points into their segments' frames."""
    segments = np.asarray(segments, dtype=int)
    d = np.asarray(world_points, dtype=float) - world_pos[segments]
    return np.einsum("pji,pj->pi", world_rot[segments], d)


def ellipsoid_world(
    model: Model, world_rot: np.ndarray, world_pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World centres ``(E, 3)`` and axis matrices ``(E, 3, 3)`` of the anatomy.

    The axis matrix maps the ellipsoid's own frame to world (columns are the
    ellipsoid's X, Y, Z axes in world); scale the columns by ``radii`` to get
    the unit-sphere-to-world linear map.
    """
    a = model.anatomy
    centers = to_world(world_rot, world_pos, a.segments, a.centers)
    axes = world_rot[a.segments] @ rot.to_matrix(a.orientations)
    return centers, axes


def _hermite_tangents(times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Catmull-Rom style tangents for non-uniformly spaced keys (zero at the ends)."""
    m = np.zeros_like(values)
    if len(times) > 2:
        m[1:-1] = (values[2:] - values[:-2]) / (times[2:] - times[:-2])[:, None]
    return m


def interpolate_translation(key_times: np.ndarray, key_values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Smooth root-translation curve through key positions (section 3.3).

    Cubic Hermite spline with Catmull-Rom tangents (zero at the first and
    last key), held constant outside the keyed range.

    Parameters
    ----------
    key_times : ndarray, shape (K,)
        Strictly increasing time codes.
    key_values : ndarray, shape (K, 3)
        Root translations, world units.
    times : ndarray, shape (T,)

    Returns
    -------
    ndarray, shape (T, 3)
    """
    kt = np.asarray(key_times, dtype=float)
    kv = np.asarray(key_values, dtype=float).reshape(len(kt), -1)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if len(kt) == 0:
        raise InputError("no translation keys to interpolate")
    if len(kt) == 1:
        return np.repeat(kv, len(t), axis=0)
    m = _hermite_tangents(kt, kv)
    tc = np.clip(t, kt[0], kt[-1])
    k = np.clip(np.searchsorted(kt, tc, side="right") - 1, 0, len(kt) - 2)
    h = kt[k + 1] - kt[k]
    s = ((tc - kt[k]) / h)[:, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * kv[k] + h10 * h[:, None] * m[k] + h01 * kv[k + 1] + h11 * h[:, None] * m[k + 1]


def interpolate_rotation(key_times: np.ndarray, key_quats: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Slerp between the keyed rotations around each time; held outside the keys.

    Returns
    -------
    ndarray, shape (T, 4)
    """
    kt = np.asarray(key_times, dtype=float)
    kq = rot.normalize(np.asarray(key_quats, dtype=float).reshape(len(kt), 4))
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if len(kt) == 0:
        raise InputError("no rotation keys to interpolate")
    if len(kt) == 1:
        return np.repeat(kq, len(t), axis=0)
    tc = np.clip(t, kt[0], kt[-1])
    k = np.clip(np.searchsorted(kt, tc, side="right") - 1, 0, len(kt) - 2)
    s = (tc - kt[k]) / (kt[k + 1] - kt[k])
    return rot.slerp(kq[k], kq[k + 1], s)


def interpolate_pose(
    hierarchy: Hierarchy, rotation_keys: dict, translation_keys: tuple | None, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Initial pose per frame from sparse per-segment keys (section 3.3).

    Parameters
    ----------
    hierarchy : Hierarchy
    rotation_keys : dict
        ``{segment index: (key_times (K,), quats (K, 4))}``; segments with no
        key keep the rest (identity) rotation.
    translation_keys : tuple or None
        ``(key_times (K,), translations (K, 3))`` of the root, or None (zero).
    times : ndarray, shape (T,)

    Returns
    -------
    root_translation : ndarray, shape (T, 3)
    rotations : ndarray, shape (T, N, 4)
    """
    t = np.atleast_1d(np.asarray(times, dtype=float))
    rots = np.tile(rot.IDENTITY, (len(t), len(hierarchy), 1))
    for i, (kt, kq) in rotation_keys.items():
        if len(kt):
            rots[:, i] = interpolate_rotation(kt, kq, t)
    if translation_keys is not None and len(translation_keys[0]):
        trans = interpolate_translation(translation_keys[0], translation_keys[1], t)
    else:
        trans = np.zeros((len(t), 3))
    return trans, rots
