"""Biovision BVH reader (pure numpy).

Handles any rotation order per joint (channels multiply in the order listed:
``Zrotation Yrotation Xrotation`` is ``R = Rz @ Ry @ Rx``), position channels
on any joint (they replace the matching offset component, the convention of
Blender and bvhio), joint names with colons or spaces (MotionBuilder /
Mixamo ``mixamorig:Hips``, 3ds Max ``Bip01 L Thigh``), tabs, CRLF line ends
and braces on the keyword line. BVH states no length unit: pass
``unit_scale`` (metres per unit) or let :func:`~.motion.guess_unit_scale`
guess it from the rest skeleton's height.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InputError
from .motion import Motion, axis_rotations, guess_unit_scale

_CHANNEL = re.compile(r"^([xyz])(position|rotation)$", re.IGNORECASE)

#: Deepest joint nesting read (a human skeleton is about 10 deep, a long tail chain 50):
#: deeper files are refused with a clear message, so nothing downstream that walks the
#: hierarchy can exhaust Python's recursion limit.
MAX_JOINT_DEPTH = 256


def _fail(path, line_no, what):
    raise InputError(f"{path}:{line_no}: {what}")


def _floats(path, line_no, tokens, n, what):
    if len(tokens) != n:
        _fail(path, line_no, f"{what} needs {n} numbers, found {len(tokens)}: {' '.join(tokens)!r}")
    try:
        return [float(t) for t in tokens]
    except ValueError:
        _fail(path, line_no, f"{what} has a non-number among {' '.join(tokens)!r}")


def _parse_hierarchy(path, lines):
    """Joints, offsets, end sites and channels; returns them and the MOTION line index."""
    names, parents, offsets, channels, end_sites = [], [], [], [], []
    stack = []  # open items: joint index, or ("end", joint index)
    pending = None  # item declared, waiting for its "{"
    for k, raw in enumerate(lines):
        line_no = k + 1
        tokens = raw.split()
        if not tokens:
            continue
        key = tokens[0].upper()
        if key == "HIERARCHY":
            continue
        if key == "MOTION":
            if stack or pending is not None:
                _fail(path, line_no, "MOTION before the hierarchy's braces are closed")
            if not names:
                _fail(path, line_no, "no ROOT joint before MOTION")
            return names, parents, offsets, channels, end_sites, k
        if key in ("ROOT", "JOINT"):
            if pending is not None:
                _fail(path, line_no, f"{key} before the '{{' of the previous joint")
            name = raw.strip()[len(tokens[0]) :].strip()
            opens = name.endswith("{")
            name = name.rstrip("{").strip()
            if not name:
                _fail(path, line_no, f"{key} without a name")
            if key == "ROOT":
                if names:
                    _fail(path, line_no, "a second ROOT (only one skeleton per file is supported)")
                parent = -1
            else:
                if not stack or not isinstance(stack[-1], int):
                    _fail(path, line_no, f"JOINT {name!r} outside a joint")
                parent = stack[-1]
            if name in names:
                _fail(path, line_no, f"joint name {name!r} is used twice")
            if len(stack) >= MAX_JOINT_DEPTH:
                _fail(
                    path,
                    line_no,
                    f"joint {name!r} is nested {len(stack) + 1} deep; at most "
                    f"{MAX_JOINT_DEPTH} levels are supported",
                )
            names.append(name)
            parents.append(parent)
            offsets.append(None)
            channels.append([])
            end_sites.append([np.nan] * 3)
            pending = len(names) - 1
            if opens:
                stack.append(pending)
                pending = None
            continue
        if key == "END":
            if not stack or not isinstance(stack[-1], int):
                _fail(path, line_no, "End Site outside a joint")
            pending = ("end", stack[-1])
            if raw.rstrip().endswith("{"):
                stack.append(pending)
                pending = None
            continue
        for t in tokens:
            if t not in "{}":
                break
        else:  # a line of braces only
            for t in tokens:
                if t == "{":
                    if pending is None:
                        _fail(path, line_no, "'{' without a ROOT, JOINT or End Site before it")
                    stack.append(pending)
                    pending = None
                else:
                    if not stack:
                        _fail(path, line_no, "'}' without a matching '{'")
                    stack.pop()
            continue
        if pending is not None or not stack:
            _fail(path, line_no, f"{tokens[0]} outside braces")
        item = stack[-1]
        if key == "OFFSET":
            xyz = _floats(path, line_no, tokens[1:], 3, "OFFSET")
            if isinstance(item, tuple):
                end_sites[item[1]] = xyz
            else:
                offsets[item] = xyz
        elif key == "CHANNELS":
            if isinstance(item, tuple):
                _fail(path, line_no, "CHANNELS inside an End Site")
            try:
                n = int(tokens[1])
            except (IndexError, ValueError):
                _fail(path, line_no, "CHANNELS needs a count then the channel names")
            names_ = tokens[2:]
            if len(names_) != n:
                _fail(
                    path, line_no, f"CHANNELS says {n} channels but names {len(names_)}: {' '.join(names_)!r}"
                )
            parsed = []
            for c in names_:
                m = _CHANNEL.match(c)
                if not m:
                    _fail(path, line_no, f"unknown channel {c!r} (expected X/Y/Z + position/rotation)")
                parsed.append((m.group(2).lower(), m.group(1).lower()))
            channels[item] = parsed
        else:
            _fail(path, line_no, f"unexpected {tokens[0]!r} in the hierarchy")
    raise InputError(f"{path}: no MOTION section (file truncated?)")


def read_bvh(path, *, unit_scale: float | None = None) -> Motion:
    """Read a BVH file into a :class:`~.motion.Motion` (file units, Y up).

    Parameters
    ----------
    path : str or Path
    unit_scale : float, optional
        Metres per file unit. When omitted it is guessed from the rest skeleton
        (:func:`~.motion.guess_unit_scale`; CMU BVH conversions come out at
        0.0254 / 0.45 = 0.05644 m, Mixamo at 0.01 m); the choice is recorded in
        ``Motion.unit_note``.

    Returns
    -------
    Motion
        Frame ``i`` is the ``i``-th data line. Rest pose = all channels zero.

    Raises
    ------
    InputError
        Unreadable or malformed file; the message names the file and line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise InputError(f"{path}: cannot read BVH file ({e.strerror})") from None
    lines = text.splitlines()
    names, parents, offsets, channels, end_sites, k = _parse_hierarchy(path, lines)
    for i, o in enumerate(offsets):
        if o is None:
            raise InputError(f"{path}: joint {names[i]!r} has no OFFSET")

    # MOTION header: "Frames: N" and "Frame Time: t" (spaces or tabs).
    header = {}
    j = k + 1
    while len(header) < 2 and j < len(lines):
        s = lines[j].strip()
        j += 1
        if not s:
            continue
        m = re.match(r"^(Frames|Frame\s+Time)\s*:\s*(\S+)\s*$", s, re.IGNORECASE)
        if not m:
            _fail(path, j, f"expected 'Frames:' and 'Frame Time:' after MOTION, found {s!r}")
        key = "frames" if m.group(1).lower() == "frames" else "time"
        try:
            header[key] = int(m.group(2)) if key == "frames" else float(m.group(2))
        except ValueError:
            _fail(path, j, f"{m.group(1)} is not a number: {m.group(2)!r}")
    if len(header) < 2:
        raise InputError(f"{path}: MOTION lacks 'Frames:' or 'Frame Time:' (file truncated?)")
    n_frames, frame_time = header["frames"], header["time"]
    if n_frames < 1 or not frame_time > 0:
        raise InputError(f"{path}: needs Frames >= 1 and Frame Time > 0, got {n_frames} and {frame_time}")

    n_ch = sum(len(c) for c in channels)
    data_lines = [(i + 1, s) for i, s in enumerate(lines[j:], start=j) if s.strip()]
    try:
        values = np.array(" ".join(s for _, s in data_lines).split(), dtype=float)
    except ValueError:
        values = None
    if values is None or values.size != n_frames * n_ch or len(data_lines) != n_frames:
        for f, (line_no, s) in enumerate(data_lines):
            toks = s.split()
            if len(toks) != n_ch:
                _fail(
                    path, line_no, f"frame {f} has {len(toks)} values, the hierarchy declares {n_ch} channels"
                )
            try:
                [float(t) for t in toks]
            except ValueError:
                _fail(path, line_no, f"frame {f} has a non-number")
        if len(data_lines) < n_frames:
            raise InputError(
                f"{path}: Frames: {n_frames} but only {len(data_lines)} frame lines (file truncated?)"
            )
        _fail(path, data_lines[n_frames][0], f"more frame lines than Frames: {n_frames}")
    values = values.reshape(n_frames, n_ch)
    bad = np.flatnonzero(~np.all(np.isfinite(values), axis=1))
    if len(bad):
        _fail(
            path,
            data_lines[int(bad[0])][0],
            f"frame {int(bad[0])} has a value that is not a finite number (nan or inf)",
        )
    for i, o in enumerate(offsets):
        if not np.all(np.isfinite(o)):
            raise InputError(f"{path}: joint {names[i]!r} has an OFFSET that is not finite")

    n = len(names)
    offsets = np.asarray(offsets, dtype=float)
    end_sites = np.asarray(end_sites, dtype=float)
    quats = np.zeros((n_frames, n, 4))
    quats[..., 3] = 1.0
    trans = None
    root_pos = np.broadcast_to(offsets[0], (n_frames, 3)).copy()
    col = 0
    for i, chans in enumerate(channels):
        rcols = [col + c for c, (kind, _) in enumerate(chans) if kind == "rotation"]
        axes = "".join(ax for kind, ax in chans if kind == "rotation")
        if rcols:
            quats[:, i] = axis_rotations(np.radians(values[:, rcols]), axes)
        for c, (kind, ax) in enumerate(chans):
            if kind != "position":
                continue
            comp = "xyz".index(ax)
            if i == 0:
                root_pos[:, comp] = values[:, col + c]
            else:
                if trans is None:
                    trans = np.broadcast_to(offsets, (n_frames, n, 3)).copy()
                trans[:, i, comp] = values[:, col + c]
        col += len(chans)
    if unit_scale is None:
        unit_scale, note = guess_unit_scale(offsets, np.asarray(parents), end_sites)
    else:
        note = "given by the caller"
    fps = 1.0 / frame_time
    if abs(fps - round(fps)) < 0.01:  # "Frame Time: .0083333" means 120 fps
        fps = float(round(fps))
    return Motion(
        names=names,
        parents=parents,
        offsets=offsets,
        end_sites=end_sites,
        rotations=quats,
        root_positions=root_pos,
        fps=fps,
        unit_scale=float(unit_scale),
        translations=trans,
        source=str(path),
        unit_note=note,
    )
