"""The common motion record of every mocap reader, and its forward kinematics.

Pure numpy. A :class:`Motion` is a joint hierarchy (parents first) with
per-frame local rotations and a root trajectory, in the motion file's own
length unit; ``Motion.unit_scale`` converts that unit to metres. Frames are
world Y up (BVH and CMU ASF are Y up). Joint ``j``'s frame maps to its
parent's by ``p_parent = R(q_j) p_j + t_j`` where ``t_j`` is the joint's
offset (or its animated translation where the file animates it), the same
convention as :func:`fauna_usd.kinematics.forward_kinematics`. The root's
parent is the world and its translation is ``root_positions[f]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import rotations as rot
from ..errors import InputError

_AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}


def axis_rotations(angles_rad: np.ndarray, axes: str) -> np.ndarray:
    """Quaternion of successive rotations about named axes, composed left to right.

    ``axes="zyx"`` with angles ``(a, b, c)`` gives ``R = Rz(a) @ Ry(b) @ Rx(c)``:
    the BVH channel convention (rotations listed in the order they multiply,
    i.e. intrinsic, the first axis outermost).

    Parameters
    ----------
    angles_rad : ndarray, shape (..., K)
        One angle per axis letter, radians.
    axes : str
        ``K`` letters from ``"xyz"`` (case-insensitive), repeats allowed.

    Returns
    -------
    ndarray, shape (..., 4)
        Quaternions (x, y, z, w).
    """
    a = np.asarray(angles_rad, dtype=float)
    axes = axes.lower()
    if a.shape[-1] != len(axes) or any(c not in _AXES for c in axes):
        raise InputError(f"axis_rotations needs one angle per axis of {axes!r}, got shape {a.shape}")
    q = np.broadcast_to(rot.IDENTITY, a.shape[:-1] + (4,)).copy()
    for k, c in enumerate(axes):
        qk = rot.from_axis_angle(np.broadcast_to(_AXES[c], a.shape[:-1] + (3,)), a[..., k])
        q = rot.multiply(q, qk)
    return q


@dataclass(frozen=True)
class Motion:
    """Skeletal motion read from a file, in the file's length unit.

    Attributes
    ----------
    names : tuple of str
        Joint names as written in the file (may contain ``:``, spaces, ...).
    parents : ndarray of int, shape (J,)
        Parent index, -1 for the root (index 0); parents come first.
    offsets : ndarray, shape (J, 3)
        Rest offset of each joint in its parent's frame, file units (root:
        its rest position in world). The zero-rotation skeleton is the rest pose.
    end_sites : ndarray, shape (J, 3)
        Offset of a joint's end site (BVH ``End Site``, ASF leaf bone tip) in the
        joint's own frame, file units; NaN where the joint has none.
    rotations : ndarray, shape (F, J, 4)
        Local joint rotations per frame, quaternions (x, y, z, w), joint frame
        in parent frame (root: in world).
    root_positions : ndarray, shape (F, 3)
        World position of the root joint per frame, file units.
    fps : float
        Frames per second.
    unit_scale : float
        Metres per file unit.
    translations : ndarray, shape (F, J, 3), or None
        Animated local translations (replacing ``offsets``) where the file animates
        non-root joints (BVH position channels on joints); None when none do.
    source : str
        The file(s) read, for messages.
    unit_note : str
        How ``unit_scale`` was found (stated by the file, given, or guessed).
    """

    names: tuple
    parents: np.ndarray
    offsets: np.ndarray
    end_sites: np.ndarray
    rotations: np.ndarray
    root_positions: np.ndarray
    fps: float
    unit_scale: float
    translations: np.ndarray | None = None
    source: str = ""
    unit_note: str = ""

    def __post_init__(self):
        set_ = object.__setattr__
        j = len(self.names)
        set_(self, "names", tuple(self.names))
        set_(self, "parents", np.asarray(self.parents, dtype=int).reshape(j))
        set_(self, "offsets", np.asarray(self.offsets, dtype=float).reshape(j, 3))
        set_(self, "end_sites", np.asarray(self.end_sites, dtype=float).reshape(j, 3))
        r = np.asarray(self.rotations, dtype=float)
        if r.ndim != 3 or r.shape[1:] != (j, 4):
            raise InputError(f"{self.source}: rotations must be (F, {j}, 4), got {r.shape}")
        set_(self, "rotations", r)
        f = r.shape[0]
        set_(self, "root_positions", np.asarray(self.root_positions, dtype=float).reshape(f, 3))
        if self.translations is not None:
            set_(self, "translations", np.asarray(self.translations, float).reshape(f, j, 3))
        if len(set(self.names)) != j:
            dup = sorted({n for n in self.names if self.names.count(n) > 1})
            raise InputError(f"{self.source}: joint names are not unique: {dup}")
        if (
            j == 0
            or self.parents[0] != -1
            or np.any(self.parents[1:] < 0)
            or np.any(self.parents[1:] >= np.arange(1, j))
        ):
            raise InputError(f"{self.source}: joints need one root first and parents before children")
        if not (self.fps > 0 and self.unit_scale > 0):
            raise InputError(
                f"{self.source}: fps ({self.fps}) and unit_scale ({self.unit_scale}) must be positive"
            )

    @property
    def n_frames(self) -> int:
        """Number of frames ``F``."""
        return self.rotations.shape[0]

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of joint ``name``; :class:`InputError` lists the joints."""
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(
                f"{self.source}: no joint {name!r}; joints are: {', '.join(self.names)}"
            ) from None


def _frames(motion: Motion, frames) -> np.ndarray:
    f = np.arange(motion.n_frames) if frames is None else np.atleast_1d(np.asarray(frames, dtype=int))
    if f.size and (f.min() < -motion.n_frames or f.max() >= motion.n_frames):
        raise InputError(
            f"{motion.source}: frames must lie in 0..{motion.n_frames - 1}, got {f.min()}..{f.max()}"
        )
    return f


def joint_frames(motion: Motion, frames=None, *, metres: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """World rotations and positions of every joint (forward kinematics).

    Parameters
    ----------
    motion : Motion
    frames : array_like of int, optional
        Frame indices (0-based, file order); all frames when omitted.
    metres : bool
        Positions in metres (``* motion.unit_scale``) instead of file units.

    Returns
    -------
    world_rot : ndarray, shape (F, J, 3, 3)
        Joint frame to world.
    world_pos : ndarray, shape (F, J, 3)
        Joint origins in world, file units (or metres).
    """
    f = _frames(motion, frames)
    local = rot.to_matrix(motion.rotations[f])
    if motion.translations is not None:
        trans = motion.translations[f]
    else:
        trans = np.broadcast_to(motion.offsets, (len(f),) + motion.offsets.shape)
    n = len(motion)
    wr = np.empty((len(f), n, 3, 3))
    wp = np.empty((len(f), n, 3))
    wr[:, 0] = local[:, 0]
    wp[:, 0] = motion.root_positions[f]
    for i in range(1, n):
        p = motion.parents[i]
        wr[:, i] = wr[:, p] @ local[:, i]
        wp[:, i] = wp[:, p] + np.einsum("fij,fj->fi", wr[:, p], trans[:, i])
    if metres:
        wp = wp * motion.unit_scale
    return wr, wp


def joint_positions(motion: Motion, frames=None, *, metres: bool = False) -> np.ndarray:
    """World joint positions ``(F, J, 3)`` per frame, file units (or metres).

    See :func:`joint_frames`.
    """
    return joint_frames(motion, frames, metres=metres)[1]


def end_site_positions(motion: Motion, frames=None, *, metres: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """World positions of the end sites: ``(joint indices (E,), positions (F, E, 3))``."""
    wr, wp = joint_frames(motion, frames)
    js = np.flatnonzero(~np.isnan(motion.end_sites[:, 0]))
    pos = wp[:, js] + np.einsum("feij,ej->fei", wr[:, js], motion.end_sites[js])
    return js, pos * (motion.unit_scale if metres else 1.0)


#: Candidate units tried by :func:`guess_unit_scale` (metres per unit).
UNIT_CANDIDATES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "CMU (ASF length 0.45)": 0.0254 / 0.45}


def guess_unit_scale(
    offsets: np.ndarray, parents: np.ndarray, end_sites: np.ndarray, *, expected_height: float = 1.7
) -> tuple[float, str]:
    """Guess metres per unit of a file that states no unit, from its rest skeleton.

    The rest pose's vertical (Y) extent, joints and end sites, is compared with
    ``expected_height`` and the candidate of :data:`UNIT_CANDIDATES` nearest in
    log ratio wins. Fits human-sized skeletons (roughly 0.8 to 3.5 m); pass the
    unit explicitly for anything else.

    Returns
    -------
    scale : float
        Metres per file unit.
    note : str
        What was measured and chosen, for messages and ``Motion.unit_note``.
    """
    n = len(parents)
    pos = np.zeros((n, 3))
    for i in range(n):
        pos[i] = offsets[i] if parents[i] < 0 else pos[parents[i]] + offsets[i]
    has = ~np.isnan(end_sites[:, 0])
    pts = np.concatenate([pos, pos[has] + end_sites[has]])
    height = float(np.ptp(pts[:, 1]))
    if not height > 0:
        return 1.0, "rest skeleton has no height: unit taken as metres"
    name, scale = min(UNIT_CANDIDATES.items(), key=lambda kv: abs(np.log(height * kv[1] / expected_height)))
    return scale, (
        f"guessed {name} from a rest height of {height:.4g} file units (expected about {expected_height} m)"
    )
