"""Acclaim ASF/AMC reader (CMU motion capture database flavour), pure numpy.

The ASF gives the skeleton: ``:units`` (``length L`` means one file unit is
``1 / L`` inch, so ``unit_scale = 0.0254 / L`` metres; CMU's 0.45 gives
0.05644 m), ``:root`` (``order`` of the AMC root columns, ``axis`` order and
``orientation`` of the root's rest frame, rest ``position``), per bone a
``direction`` (unit, world axes at rest), ``length``, ``axis a b c ORDER``
(the bone's local frame C in world) and ``dof`` (the AMC columns), and a
``:hierarchy``. The AMC gives one record per frame: a frame number, then
``bone values...`` in the bone's ``dof`` order, in degrees unless the ASF or
AMC says radians. ``#`` comment lines are skipped anywhere.

Joints of the resulting :class:`~.motion.Motion`: ``root`` then one joint
per bone, parents first (depth first along the hierarchy). Joint ``b`` sits at
the start of bone ``b`` (the end of its parent bone), so its offset is the
parent bone's ``direction * length`` (zero under the root) and a leaf bone's
own ``direction * length`` is its end site. Rest frames are world aligned; a
bone's local rotation is ``C M C^-1`` with ``M`` its AMC rotation (each
rotation list is applied in the order written: ``rx ry rz`` and ``XYZ`` mean
``Rz @ Ry @ Rx``). Frame ``i`` of the motion is the ``i``-th AMC record
(labelled ``i + 1`` in CMU files).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import rotations as rot
from ..errors import InputError
from .motion import Motion, axis_rotations

_ROT_DOFS = ("rx", "ry", "rz")
_TRANS_DOFS = ("tx", "ty", "tz")


def _ordered_rotation(angles_rad: np.ndarray, order: str) -> np.ndarray:
    """Rotations applied in the written order (first letter first): ``XYZ`` -> Rz Ry Rx."""
    return axis_rotations(np.asarray(angles_rad)[..., ::-1], order[::-1].lower())


def _read_lines(path: Path, what: str) -> list:
    try:
        return path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise InputError(f"{path}: cannot read {what} file ({e.strerror})") from None


def _num(path, line_no, tok, what):
    try:
        return float(tok)
    except ValueError:
        raise InputError(f"{path}:{line_no}: {what} is not a number: {tok!r}") from None


def _parse_asf(path: Path) -> dict:
    lines = _read_lines(path, "ASF")
    asf = {
        "length": 1.0,
        "angle": "deg",
        "root_order": ["TX", "TY", "TZ", "RX", "RY", "RZ"],
        "root_axis": "XYZ",
        "root_position": [0.0, 0.0, 0.0],
        "root_orientation": [0.0, 0.0, 0.0],
        "bones": {},
        "children": {},
    }
    section, bone = None, None
    for k, raw in enumerate(lines):
        line_no = k + 1
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        tok = s.split()
        if s.startswith(":"):
            section = tok[0][1:].lower()
            if section in ("units",) and len(tok) > 1:
                tok = tok[1:]  # ":units length 0.45" on one line
            else:
                continue
        if section == "units":
            if len(tok) >= 2 and tok[0].lower() == "length":
                asf["length"] = _num(path, line_no, tok[1], "units length")
                if not asf["length"] > 0:
                    raise InputError(f"{path}:{line_no}: units length must be positive")
            elif len(tok) >= 2 and tok[0].lower() == "angle":
                asf["angle"] = tok[1].lower()[:3]
                if asf["angle"] not in ("deg", "rad"):
                    raise InputError(f"{path}:{line_no}: angle unit {tok[1]!r} is not deg or rad")
        elif section == "root":
            key = tok[0].lower()
            if key == "order":
                asf["root_order"] = [t.upper() for t in tok[1:]]
            elif key == "axis":
                asf["root_axis"] = tok[1].upper()
            elif key in ("position", "orientation"):
                if len(tok) != 4:
                    raise InputError(f"{path}:{line_no}: root {key} needs 3 numbers")
                asf["root_" + key] = [_num(path, line_no, t, f"root {key}") for t in tok[1:]]
        elif section == "bonedata":
            key = tok[0].lower()
            if key == "begin":
                bone = {
                    "line": line_no,
                    "dof": [],
                    "axis": [0.0, 0.0, 0.0],
                    "order": "XYZ",
                    "direction": None,
                    "length": None,
                    "name": None,
                }
            elif bone is None:
                raise InputError(f"{path}:{line_no}: {tok[0]!r} outside a begin/end bone block")
            elif key == "end":
                for need in ("name", "direction", "length"):
                    if bone[need] is None:
                        raise InputError(f"{path}:{bone['line']}: bone block has no {need}")
                if bone["name"] in asf["bones"] or bone["name"] == "root":
                    raise InputError(f"{path}:{bone['line']}: bone name {bone['name']!r} used twice")
                asf["bones"][bone["name"]] = bone
                bone = None
            elif key == "name":
                bone["name"] = tok[1] if len(tok) > 1 else None
            elif key == "direction":
                if len(tok) != 4:
                    raise InputError(f"{path}:{line_no}: direction needs 3 numbers")
                bone["direction"] = [_num(path, line_no, t, "direction") for t in tok[1:]]
            elif key == "length":
                bone["length"] = _num(path, line_no, tok[1], "length")
            elif key == "axis":
                if len(tok) != 5:
                    raise InputError(f"{path}:{line_no}: axis needs 3 angles and an order like XYZ")
                bone["axis"] = [_num(path, line_no, t, "axis") for t in tok[1:4]]
                bone["order"] = tok[4].upper()
                if sorted(bone["order"]) != ["X", "Y", "Z"]:
                    raise InputError(f"{path}:{line_no}: axis order {tok[4]!r} is not a permutation of XYZ")
            elif key == "dof":
                dof = [t.lower() for t in tok[1:]]
                bad = [d for d in dof if d not in _ROT_DOFS + _TRANS_DOFS + ("l",)]
                if bad:
                    raise InputError(f"{path}:{line_no}: unknown dof {bad[0]!r}")
                bone["dof"] = dof
            # id, limits, bodymass, cofmass: not needed for kinematics.
        elif section == "hierarchy":
            if tok[0].lower() in ("begin", "end"):
                continue
            parent = tok[0]
            if parent != "root" and parent not in asf["bones"]:
                raise InputError(f"{path}:{line_no}: hierarchy names unknown bone {parent!r}")
            for c in tok[1:]:
                if c not in asf["bones"]:
                    raise InputError(f"{path}:{line_no}: hierarchy names unknown bone {c!r}")
                asf["children"].setdefault(parent, []).append(c)
    if bone is not None:
        raise InputError(f"{path}:{bone['line']}: bone block not closed by 'end' (truncated?)")
    if not asf["bones"]:
        raise InputError(f"{path}: no :bonedata bones")
    if "root" not in asf["children"]:
        raise InputError(f"{path}: no :hierarchy (or no bone under root)")
    for r in asf["root_order"]:
        if r.lower() not in _ROT_DOFS + _TRANS_DOFS:
            raise InputError(f"{path}: root order {r!r} is not one of TX TY TZ RX RY RZ")
    return asf


def _parse_amc(path: Path, dof_counts: dict) -> tuple:
    """Per-joint value arrays ``{name: (F, k)}``, the first frame label and the angle unit."""
    lines = _read_lines(path, "AMC")
    values = {name: [] for name in dof_counts}
    where = {name: [] for name in dof_counts}
    n_frames, first, angle = 0, None, None
    seen = set()
    for k, raw in enumerate(lines):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if s.startswith(":"):
            key = s[1:].upper()
            if key in ("DEGREES", "RADIANS"):
                angle = key[:3].lower()
            continue
        tok = s.split()
        if len(tok) == 1 and tok[0].isdigit():
            if n_frames and len(seen) != len(values):
                missing = sorted(set(values) - seen)
                raise InputError(
                    f"{path}:{k + 1}: frame {n_frames - 1 + (first or 0)} lacks joints {missing}"
                )
            first = int(tok[0]) if first is None else first
            n_frames += 1
            seen = set()
            continue
        name = tok[0]
        if name not in values:
            raise InputError(f"{path}:{k + 1}: joint {name!r} is not in the ASF (or has no dof)")
        if n_frames == 0:
            raise InputError(f"{path}:{k + 1}: joint values before the first frame number")
        if name in seen:
            raise InputError(f"{path}:{k + 1}: joint {name!r} given twice in one frame")
        if len(tok) - 1 != dof_counts[name]:
            raise InputError(
                f"{path}:{k + 1}: joint {name!r} has {len(tok) - 1} values, the "
                f"ASF declares {dof_counts[name]} dof"
            )
        seen.add(name)
        values[name].append(tok[1:])
        where[name].append(k + 1)
    if n_frames == 0:
        raise InputError(f"{path}: no frames")
    if len(seen) != len(values):
        missing = sorted(set(values) - seen)
        raise InputError(f"{path}: last frame lacks joints {missing} (file truncated?)")
    arrays = {}
    for name, v in values.items():
        try:
            arrays[name] = np.array(v, dtype=float).reshape(n_frames, dof_counts[name])
        except ValueError:
            for vals, line_no in zip(v, where[name]):
                for t in vals:
                    _num(path, line_no, t, f"a value of {name!r}")
            raise
    return arrays, first, angle


def read_asf_amc(asf_path, amc_path, *, fps: float = 120.0) -> Motion:
    """Read a CMU/Acclaim skeleton (ASF) and motion (AMC) into a :class:`~.motion.Motion`.

    Parameters
    ----------
    asf_path, amc_path : str or Path
    fps : float
        Frame rate; AMC files do not state it (CMU captures are 120 Hz).

    Returns
    -------
    Motion
        Joints ``root`` + bones, file units (``unit_scale`` from ``:units length``),
        Y up as in CMU files; see the module docstring for the joint layout.

    Raises
    ------
    InputError
        Malformed or inconsistent files; the message names the file and line.
    """
    asf_path, amc_path = Path(asf_path), Path(amc_path)
    asf = _parse_asf(asf_path)
    bones = asf["bones"]
    # Joint order: depth first from the root, children in hierarchy order.
    names, parents = ["root"], [-1]
    stack = [(c, 0) for c in reversed(asf["children"]["root"])]
    while stack:
        name, parent = stack.pop()
        if name in names:
            raise InputError(f"{asf_path}: bone {name!r} appears twice in the hierarchy")
        names.append(name)
        parents.append(parent)
        i = len(names) - 1
        stack.extend((c, i) for c in reversed(asf["children"].get(name, [])))
    unplaced = sorted(set(bones) - set(names))
    if unplaced:
        raise InputError(f"{asf_path}: bones {unplaced} are not in the :hierarchy")
    for name in names[1:]:
        if any(d in _TRANS_DOFS or d == "l" for d in bones[name]["dof"]):
            raise InputError(
                f"{asf_path}: bone {name!r} has translation/length dof "
                f"{bones[name]['dof']}; only rotations are supported on bones"
            )

    dof_counts = {"root": len(asf["root_order"])}
    dof_counts.update({b: len(bones[b]["dof"]) for b in names[1:] if bones[b]["dof"]})
    values, first, amc_angle = _parse_amc(amc_path, dof_counts)
    angle = amc_angle or asf["angle"]
    to_rad = np.radians if angle == "deg" else (lambda a: np.asarray(a, float))
    asf_rad = np.radians if asf["angle"] == "deg" else (lambda a: np.asarray(a, float))
    n_frames = len(values["root"])

    n = len(names)
    bone_vec = {b: np.asarray(bones[b]["direction"]) * bones[b]["length"] for b in bones}
    offsets = np.zeros((n, 3))
    offsets[0] = asf["root_position"]
    end_sites = np.full((n, 3), np.nan)
    for i in range(1, n):
        p = parents[i]
        if p > 0:
            offsets[i] = bone_vec[names[p]]
        if not asf["children"].get(names[i]):
            end_sites[i] = bone_vec[names[i]]

    quats = np.zeros((n_frames, n, 4))
    quats[..., 3] = 1.0
    # Root: translations and rotations by the :root order; rest frame from orientation.
    order = [r.lower() for r in asf["root_order"]]
    root_vals = values["root"]
    root_pos = np.broadcast_to(np.asarray(asf["root_position"], float), (n_frames, 3)).copy()
    for c, d in enumerate(order):
        if d in _TRANS_DOFS:
            root_pos[:, "xyz".index(d[1])] = root_vals[:, c]
    rc = [c for c, d in enumerate(order) if d in _ROT_DOFS]
    m_root = _ordered_rotation(to_rad(root_vals[:, rc]), "".join(order[c][1] for c in rc))
    c_root = _ordered_rotation(asf_rad(asf["root_orientation"]), asf["root_axis"])
    quats[:, 0] = _conjugated(c_root, m_root)
    for i in range(1, n):
        b = bones[names[i]]
        if not b["dof"]:
            continue
        m = _ordered_rotation(to_rad(values[names[i]]), "".join(d[1] for d in b["dof"]))
        c = _ordered_rotation(asf_rad(b["axis"]), b["order"])
        quats[:, i] = _conjugated(c, m)
    return Motion(
        names=names,
        parents=parents,
        offsets=offsets,
        end_sites=end_sites,
        rotations=quats,
        root_positions=root_pos,
        fps=float(fps),
        unit_scale=0.0254 / asf["length"],
        source=f"{asf_path} + {amc_path}",
        unit_note=f"ASF :units length {asf['length']} (1/{asf['length']} inch a unit)",
    )


def _conjugated(c: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``C M C^-1`` as quaternions (``c`` (4,), ``m`` (F, 4))."""
    return rot.multiply(
        rot.multiply(np.broadcast_to(c, m.shape), m), np.broadcast_to(rot.conjugate(c), m.shape)
    )
