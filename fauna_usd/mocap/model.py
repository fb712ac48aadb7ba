"""Creature models and poses from a motion file's skeleton (pure numpy).

:func:`model_from_motion` builds a :class:`fauna_usd.kinematics.Model` with
one segment per motion joint: segment ``j``'s frame is joint ``j``'s frame,
its rest offset the joint's offset (metres), so the model's rest pose is the
motion's zero-rotation skeleton, world Y up. :func:`pose_from_motion` gives
the model's pose at a frame: the motion's local rotations unchanged and the
root translation ``root_positions[f] - offsets[0]`` (metres), so that
:func:`fauna_usd.kinematics.forward_kinematics` of the model reproduces
:func:`~.motion.joint_positions` (in metres).

Segment names are the joint names made valid USD prim names by
:func:`segment_names` (``mixamorig:Hips`` -> ``mixamorig_Hips``,
``Bip01 L Thigh`` -> ``Bip01_L_Thigh``); ``joint_name_map(motion)`` gives
the mapping from file names to segment names.
"""

from __future__ import annotations

import re

import numpy as np

from .. import rotations as rot
from ..errors import InputError
from ..kinematics import Anatomy, Hierarchy, Model
from .motion import Motion

_ARM = (
    "arm",
    "shoulder",
    "clavicle",
    "collar",
    "hand",
    "finger",
    "thumb",
    "wrist",
    "elbow",
    "humerus",
    "radius",
    "index",
    "middle",
    "ring",
    "pinky",
)
_LEG = (
    "leg",
    "thigh",
    "femur",
    "tibia",
    "knee",
    "foot",
    "toe",
    "ankle",
    "hip",
    "calf",
    "shin",
    "heel",
    "paw",
    "hock",
)
_SPINE = ("spine", "back", "chest", "thorax", "torso", "abdomen", "waist", "pelvis")
_TAIL = ("tail",)
_FRONT = ("front", "fore")
_HIND = ("hind", "rear", "back")


def segment_names(names) -> tuple:
    """Valid, unique USD prim names for joint names (order kept).

    Every character outside ``[A-Za-z0-9_]`` becomes ``_``, a leading digit
    gets a ``_`` prefix, an empty name becomes ``joint``, and later duplicates
    get ``_2``, ``_3``... suffixes.
    """
    out, used = [], set()
    for n in names:
        s = re.sub(r"[^A-Za-z0-9_]", "_", str(n)) or "joint"
        if s[0].isdigit():
            s = "_" + s
        base, k = s, 2
        while s in used:
            s = f"{base}_{k}"
            k += 1
        used.add(s)
        out.append(s)
    return tuple(out)


def joint_name_map(motion: Motion) -> dict:
    """``{joint name in the file: segment name in the model}``."""
    return dict(zip(motion.names, segment_names(motion.names)))


def _words(name: str) -> list:
    """Lower-case words of a joint name: namespace dropped, camelCase/_/space/./digits split."""
    base = str(name).rsplit(":", 1)[-1]
    return [w.lower() for w in re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+", base)]


def limb_chain(name: str) -> tuple[str, str]:
    """``(limb, side)`` guessed from a joint name, e.g. ``("leg", "L")``.

    Limb is ``arm``, ``leg``, ``spine``, ``tail`` or ``""``; side is ``L``, ``R``
    or ``""``, and for legs may be prefixed ``F``/``H`` (front / hind) when the
    name says so. Recognises ``LeftUpLeg``, ``LHipJoint``, ``lfemur``,
    ``Bip01 L Thigh``, ``thigh_l``, ``mixamorig:RightHand``, ``front_left_knee``.
    """
    words = _words(name)
    joined = "".join(words)
    side = ""
    if any(w in ("l", "left") for w in words):
        side = "L"
    elif any(w in ("r", "right") for w in words):
        side = "R"
    elif words and words[0][:1] in ("l", "r") and any(words[0][1:].startswith(k) for k in _ARM + _LEG):
        side = words[0][0].upper()  # CMU ASF: lfemur, rhumerus
    limb = ""
    if any(k in joined for k in _TAIL):
        limb = "tail"
    elif any(k in joined for k in _ARM):
        limb = "arm"
    elif any(k in joined for k in _LEG):
        limb = "leg"
    elif any(k in joined for k in _SPINE):
        limb = "spine"
    if limb == "leg" and side:
        if any(w in _FRONT for w in words):
            side = "F" + side
        elif any(w in _HIND for w in words):
            side = "H" + side
    if limb in ("arm", "leg") and not side:
        limb = "spine" if "hip" in joined or "pelvis" in joined else ""
    return limb, side


def _chains(motion: Motion) -> list:
    """Chain name per joint: by name, else inherited from a limb parent."""
    chains = []
    for i, n in enumerate(motion.names):
        limb, side = limb_chain(n)
        c = limb + side if limb in ("arm", "leg") else limb
        p = motion.parents[i]
        if not c and p >= 0 and chains[p] not in ("", "spine"):
            c = chains[p]  # fingers, toes, end joints below a limb
        chains.append(c)
    if motion.names and chains[0] == "spine":
        chains[0] = ""  # the root (pelvis) moves the whole body
    return _quadruped_chains(motion, chains)


def _quadruped_chains(motion: Motion, chains: list, *, reach: float = 0.25) -> list:
    """Rename arm/leg chains to front/hind legs when the rest skeleton stands on its arms.

    A creature is taken as a quadruped when every ``arm*`` chain reaches, at rest,
    within ``reach`` times the rest height of the lowest leg point (a human's hands
    hang at about half its height, a dog's front paws touch the ground).
    """
    arms = sorted({c for c in chains if c.startswith("arm")})
    legs = sorted({c for c in chains if c.startswith("leg") and c[3:] in ("L", "R")})
    if not arms or not legs:
        return chains
    n = len(motion)
    pos = np.zeros((n, 3))
    for i in range(n):
        p = motion.parents[i]
        pos[i] = motion.offsets[i] if p < 0 else pos[p] + motion.offsets[i]
    has = ~np.isnan(motion.end_sites[:, 0])
    tips = np.where(has[:, None], pos + np.nan_to_num(motion.end_sites), pos)
    y = np.minimum(pos[:, 1], tips[:, 1])
    height = np.ptp(np.concatenate([pos[:, 1], tips[has, 1]]))
    low = {c: y[[i for i, ci in enumerate(chains) if ci == c]].min() for c in arms + legs}
    ground = min(low[c] for c in legs)
    if height > 0 and all(low[c] - ground < reach * height for c in arms):
        rename = {c: "legF" + c[3:] for c in arms}
        rename.update({c: "legH" + c[3:] for c in legs})
        return [rename.get(c, c) for c in chains]
    return chains


def _axis_quat(axis: np.ndarray) -> np.ndarray:
    """Quaternions ``(B, 4)`` turning +Y onto unit ``axis (B, 3)`` (shortest arc)."""
    y = np.array([0.0, 1.0, 0.0])
    axis = rot.normalize(axis)
    c = np.cross(y, axis)
    s = np.linalg.norm(c, axis=-1)
    ang = np.arctan2(s, axis @ y)
    ax = np.where(s[:, None] > 1e-9, c / np.where(s > 1e-9, s, 1.0)[:, None], np.array([1.0, 0.0, 0.0]))
    return rot.from_axis_angle(ax, ang)


def model_from_motion(
    motion: Motion,
    *,
    name: str,
    scale: float | None = None,
    radius_fraction: float = 0.15,
    min_radius: float = 0.01,
    min_bone: float = 1e-6,
) -> Model:
    """A :class:`~fauna_usd.kinematics.Model` with one segment per joint of ``motion``.

    Parameters
    ----------
    motion : Motion
    name : str
        Model name.
    scale : float, optional
        World units per file unit; default ``motion.unit_scale`` (model in metres).
    radius_fraction : float
        Ellipsoid cross radius as a fraction of its bone's length.
    min_radius : float
        Smallest ellipsoid radius, world units (metres by default).
    min_bone : float
        Bones (joint-to-child or joint-to-end-site offsets) shorter than this,
        world units, get no ellipsoid (e.g. CMU's zero offsets under the hips).

    Returns
    -------
    Model
        Segments named by :func:`segment_names`, parents and rest offsets from
        the motion (times ``scale``). A segment's axis and length point to its
        child on the body's centre line (a child with no side in its name),
        else its longest child offset or end site; zero-length segments get
        axis +Y and length 0. One ellipsoid per bone, on the bone's parent
        segment, centred mid-bone, long axis (its +Y) along the bone, radii
        ``(r, L / 2, r)`` with ``r = max(radius_fraction * L, min_radius)``.
        Chains by limb from the joint names (:func:`limb_chain`: ``armL``,
        ``legR``, ``legFL``, ``spine``, ``tail``), inherited by unnamed joints
        below a limb; when the rest skeleton stands on its ``arm`` chains (a
        quadruped such as DeepMimic's dog) they become ``legFL``/``legFR`` and the
        legs ``legHL``/``legHR``. Influence ``chain`` for spine and tail, else ``own``.
        No joint limits.
    """
    if not isinstance(motion, Motion):
        raise InputError(f"model_from_motion needs a Motion, got {type(motion).__name__}")
    s = motion.unit_scale if scale is None else float(scale)
    if not (s > 0 and radius_fraction > 0 and min_radius > 0 and min_bone >= 0):
        raise InputError(
            "scale, radius_fraction and min_radius must be positive, "
            f"got {s}, {radius_fraction}, {min_radius}"
        )
    n = len(motion)
    seg_names = segment_names(motion.names)
    offsets = motion.offsets * s
    ends = motion.end_sites * s
    chains = _chains(motion)
    sided = [bool(limb_chain(nm)[1]) for nm in motion.names]

    axes = np.tile([0.0, 1.0, 0.0], (n, 1))
    lengths = np.zeros(n)
    bone_seg, bone_vec = [], []
    for i in range(n):
        kids = np.flatnonzero(motion.parents == i)
        vecs = [offsets[c] for c in kids]
        central = [not sided[c] for c in kids]
        if not np.isnan(ends[i, 0]):
            vecs.append(ends[i])
            central.append(True)
        lens = np.array([np.linalg.norm(v) for v in vecs])
        for v, ln in zip(vecs, lens):
            if ln > min_bone:
                bone_seg.append(i)
                bone_vec.append(v)
        if len(vecs) and lens.max() > min_bone:
            pick = np.flatnonzero(np.array(central) & (lens > min_bone))
            k = pick[np.argmax(lens[pick])] if len(pick) else int(np.argmax(lens))
            axes[i] = vecs[k] / lens[k]
            lengths[i] = lens[k]
    hier = Hierarchy(
        names=seg_names,
        parents=motion.parents,
        rest_offsets=offsets,
        axes=axes,
        lengths=lengths,
        chains=chains,
        influence=["chain" if c in ("spine", "tail") else "own" for c in chains],
    )
    if not bone_vec:
        raise InputError(f"{motion.source}: the skeleton has no bone longer than {min_bone}")
    bone_vec = np.array(bone_vec)
    bl = np.linalg.norm(bone_vec, axis=1)
    r = np.maximum(radius_fraction * bl, min_radius)
    radii = np.stack([r, np.maximum(bl / 2, min_radius), r], axis=1)
    count = {}
    enames = []
    for b in bone_seg:
        count[b] = count.get(b, 0) + 1
        enames.append(f"{seg_names[b]}_geo" + ("" if count[b] == 1 else f"{count[b]}"))
    anatomy = Anatomy(
        segments=np.array(bone_seg),
        centers=bone_vec / 2,
        radii=radii,
        orientations=_axis_quat(bone_vec / bl[:, None]),
        names=enames,
    )
    return Model(name=name, hierarchy=hier, anatomy=anatomy)


def pose_from_motion(
    motion: Motion, frame, *, scale: float | None = None, tolerance: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of :func:`model_from_motion`'s model at a frame (or frames).

    Parameters
    ----------
    motion : Motion
    frame : int or array_like of int
        0-based frame index(es) into the motion.
    scale : float, optional
        World units per file unit, as given to :func:`model_from_motion`.
    tolerance : float
        Largest animated change of a non-root joint's translation (file units)
        accepted; a rigid model cannot follow more.

    Returns
    -------
    root_translation : ndarray, shape (3,) (or (F, 3))
        Added to the root's rest offset, world units.
    rotations : ndarray, shape (J, 4) (or (F, J, 4))
        Local segment rotations, quaternions (x, y, z, w).
    """
    s = motion.unit_scale if scale is None else float(scale)
    f = np.asarray(frame)
    if f.dtype.kind not in "iu":
        raise InputError(f"frame must be an integer index, got {frame!r}")
    if f.size and (f.min() < -motion.n_frames or f.max() >= motion.n_frames):
        raise InputError(f"{motion.source}: frame {frame} is outside 0..{motion.n_frames - 1}")
    if motion.translations is not None:
        dev = np.abs(motion.translations[f][..., 1:, :] - motion.offsets[1:]).max(initial=0.0)
        if dev > tolerance:
            raise InputError(
                f"{motion.source}: non-root joints are translated by up to "
                f"{dev:.4g} file units at frame {frame}; a rigid model cannot "
                f"follow (tolerance {tolerance})"
            )
    return ((motion.root_positions[f] - motion.offsets[0]) * s, motion.rotations[f].copy())
