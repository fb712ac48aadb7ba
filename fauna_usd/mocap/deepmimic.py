"""DeepMimic motion reader (``motions/*.txt`` with ``characters/*.txt``), pure numpy.

A DeepMimic character file lists joints (``Skeleton.Joints``: ``ID``,
``Name``, ``Type`` none / spherical / revolute / fixed, ``Parent``, offset
``AttachX/Y/Z`` in the parent frame, metres, rest rotation ``AttachTheta*``)
and bodies (``BodyDefs``, one per joint). A motion file has ``Frames``: each
``[dt, root position (3), root quaternion (w, x, y, z), then per non-root
joint in ID order a quaternion (w, x, y, z) (spherical), one angle in radians
about the joint's Z axis (revolute) or nothing (fixed)]``. World Y up,
metres.

The root's ``Attach`` is ignored (the motion places the root). A leaf
joint's end site is taken as twice its body's ``Attach`` offset (the far
side of a body centred there), none when that is zero. ``AttachTheta``
must be zero (no DeepMimic character we know uses it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import rotations as rot
from ..errors import InputError
from .motion import Motion

_WIDTH = {"none": 0, "spherical": 4, "revolute": 1, "fixed": 0}


def _load_json(path: Path, what: str):
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(f"{path}: cannot read DeepMimic {what} file ({e.strerror})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{path}:{e.lineno}: not a DeepMimic {what} file ({e.msg})") from None


def read_deepmimic(motion_path, character_path) -> Motion:
    """Read a DeepMimic motion and its character into a :class:`~.motion.Motion`.

    Parameters
    ----------
    motion_path : str or Path
        ``motions/<name>.txt``.
    character_path : str or Path
        ``characters/<character>.txt`` describing the joints.

    Returns
    -------
    Motion
        Joints in character ID order, metres (``unit_scale`` 1), fps from the
        frames' ``dt``.

    Raises
    ------
    InputError
        Malformed files or frames whose width does not fit the character.
    """
    motion_path, character_path = Path(motion_path), Path(character_path)
    char = _load_json(character_path, "character")
    try:
        joints = sorted(char["Skeleton"]["Joints"], key=lambda j: int(j["ID"]))
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{character_path}: no Skeleton.Joints list with IDs") from None
    names, parents, offsets, kinds = [], [], [], []
    for k, j in enumerate(joints):
        try:
            jid, name, kind, parent = int(j["ID"]), str(j["Name"]), str(j["Type"]), int(j["Parent"])
            off = [float(j[f"Attach{a}"]) for a in "XYZ"]
            theta = [float(j.get(f"AttachTheta{a}", 0.0)) for a in "XYZ"]
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"{character_path}: joint #{k} lacks or mangles {e}") from None
        if jid != k or (k == 0) != (parent == -1) or parent >= k:
            raise InputError(
                f"{character_path}: joint {name!r} has ID {jid} and parent "
                f"{parent}; expected IDs 0.. with parents first, root first"
            )
        if kind not in _WIDTH:
            raise InputError(
                f"{character_path}: joint {name!r} has type {kind!r}, expected one of {', '.join(_WIDTH)}"
            )
        if any(theta):
            raise InputError(
                f"{character_path}: joint {name!r} has a non-zero AttachTheta {theta}; not supported"
            )
        names.append(name)
        parents.append(parent)
        offsets.append(off if k else [0.0, 0.0, 0.0])
        kinds.append(kind)
    n = len(names)
    end_sites = np.full((n, 3), np.nan)
    bodies = {int(b.get("ID", -1)): b for b in char.get("BodyDefs", []) if isinstance(b, dict)}
    for i in range(1, n):
        if i not in parents and i in bodies:
            att = np.array([float(bodies[i].get(f"Attach{a}", 0.0)) for a in "XYZ"])
            if np.linalg.norm(att) > 0:
                end_sites[i] = 2.0 * att

    mot = _load_json(motion_path, "motion")
    frames = mot.get("Frames") if isinstance(mot, dict) else None
    if not frames:
        raise InputError(f"{motion_path}: no 'Frames' list")
    width = 8 + sum(_WIDTH[k] for k in kinds[1:])
    try:
        data = np.array(frames, dtype=float)
    except (ValueError, TypeError):
        lens = [len(f) if isinstance(f, list) else -1 for f in frames]
        bad = next(i for i, ln in enumerate(lens) if ln != width)
        raise InputError(
            f"{motion_path}: frame {bad} has {lens[bad]} values, character "
            f"{character_path.name} needs {width}"
        ) from None
    if data.ndim != 2 or data.shape[1] != width:
        raise InputError(
            f"{motion_path}: frames have {data.shape[-1]} values, character "
            f"{character_path.name} needs {width}"
        )
    dt = data[:, 0]
    if not np.any(dt > 0):
        raise InputError(f"{motion_path}: no frame has a positive dt")
    fps = 1.0 / float(np.median(dt[dt > 0]))
    if abs(fps - round(fps)) < 0.01:
        fps = float(round(fps))
    n_frames = len(data)
    quats = np.zeros((n_frames, n, 4))
    quats[..., 3] = 1.0
    quats[:, 0] = rot.normalize(data[:, [5, 6, 7, 4]])
    col = 8
    for i in range(1, n):
        if kinds[i] == "spherical":
            quats[:, i] = rot.normalize(data[:, [col + 1, col + 2, col + 3, col]])
        elif kinds[i] == "revolute":
            quats[:, i] = rot.from_axis_angle(np.broadcast_to([0.0, 0.0, 1.0], (n_frames, 3)), data[:, col])
        col += _WIDTH[kinds[i]]
    return Motion(
        names=names,
        parents=parents,
        offsets=offsets,
        end_sites=end_sites,
        rotations=quats,
        root_positions=data[:, 1:4],
        fps=fps,
        unit_scale=1.0,
        source=f"{motion_path} + {character_path}",
        unit_note="DeepMimic files are in metres",
    )
