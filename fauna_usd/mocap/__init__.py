"""Motion import: BVH, CMU ASF/AMC and DeepMimic motions as one :class:`Motion` record.

Pure numpy. Readers return motions in the file's own length unit with
``Motion.unit_scale`` metres per unit; :func:`joint_positions` gives world
joint positions by forward kinematics; :func:`model_from_motion` and
:func:`pose_from_motion` turn a motion's skeleton and frames into a
:class:`fauna_usd.kinematics.Model` and its poses (metres).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .asf import read_asf_amc
from .bvh import read_bvh
from .deepmimic import read_deepmimic
from .model import joint_name_map, limb_chain, model_from_motion, pose_from_motion, segment_names
from .motion import (
    Motion,
    axis_rotations,
    end_site_positions,
    guess_unit_scale,
    joint_frames,
    joint_positions,
)

__all__ = [
    "Motion",
    "axis_rotations",
    "end_site_positions",
    "guess_unit_scale",
    "joint_frames",
    "joint_positions",
    "read_bvh",
    "read_asf_amc",
    "read_deepmimic",
    "load_motion",
    "model_from_motion",
    "pose_from_motion",
    "segment_names",
    "joint_name_map",
    "limb_chain",
    "SUFFIXES",
]

#: Motion file suffixes :func:`load_motion` reads.
SUFFIXES = (".bvh", ".amc", ".txt", ".json")


def _find_skeleton(path: Path, suffix: str, guesses: list) -> Path:
    for g in guesses:
        if g.is_file():
            return g
    raise InputError(
        f"{path}: no skeleton given and none found (looked for "
        f"{', '.join(str(g) for g in guesses)}); pass skeleton=<{suffix} file>"
    )


def load_motion(path, skeleton=None, *, unit_scale: float | None = None) -> Motion:
    """Read a motion file, dispatching on its suffix.

    Parameters
    ----------
    path : str or Path
        ``.bvh`` (BVH), ``.amc`` (Acclaim motion; needs an ASF skeleton) or
        ``.txt`` / ``.json`` (DeepMimic motion; needs a character file).
    skeleton : str or Path, optional
        The ASF of an AMC, or the DeepMimic character of a motion. When
        omitted: for ``SS_TT.amc`` the CMU naming ``SS.asf`` next to it, else the
        only ``.asf`` there; for DeepMimic ``motions/<char>_<clip>.txt`` the file
        ``characters/<char>.txt`` beside the ``motions`` folder.
    unit_scale : float, optional
        Metres per file unit for BVH (guessed when omitted); ignored by the
        formats that state their unit.

    Raises
    ------
    InputError
        Unknown suffix, missing skeleton, or a reader's error.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return read_bvh(path, unit_scale=unit_scale)
    if suffix == ".amc":
        if skeleton is None:
            guesses = [path.with_name(path.stem.split("_")[0] + ".asf")]
            others = sorted(path.parent.glob("*.asf"))
            if len(others) == 1:
                guesses.append(others[0])
            skeleton = _find_skeleton(path, ".asf", guesses)
        return read_asf_amc(skeleton, path)
    if suffix in (".txt", ".json"):
        if skeleton is None:
            char = path.stem.split("_")[0]
            guesses = [
                path.parent.parent / "characters" / f"{char}{suffix}",
                path.parent / "characters" / f"{char}{suffix}",
            ]
            skeleton = _find_skeleton(path, "character", guesses)
        return read_deepmimic(path, skeleton)
    raise InputError(
        f"{path}: unknown motion file suffix {path.suffix!r}; expected one of {', '.join(SUFFIXES)}"
    )
