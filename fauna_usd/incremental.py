"""Which frames a track must re-track: digests of the inputs each frame's step reads.

A track records, with its progress in solve.usda, a digest per frame of each
input part the frame's step reads (:func:`input_record`): the key-interpolated
pose and what is keyed there; per snake its user points (and the points its
propagation or reference shape reads from other user frames), its held
anchors, its enable flag and its settings; the frame's matte file (its
path, size and modification time). The next track compares them with
the present inputs (:func:`plan`): frames before the earliest differing frame
read the same inputs, so their results stand, and tracking restarts there
from the state the previous run had (as ``--resume`` restores it).

Pure Python and numpy; the record is plain dicts, strings and ints (it is
stored in solve.usda's customLayerData).
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .prediction import KeyPoses
from .two_way import reset_frames

if TYPE_CHECKING:
    from .projection import ImagePlane
    from .stage.track_inputs import TrackInputs, TrackSnake

__all__ = ["Plan", "input_record", "plan"]

#: Version of the record's layout; a record of another version means a full run.
VERSION = 3  # 2: the mattes' part; 3: the key prior's growth beyond the keys


def _feed(h, obj) -> None:
    """Feed ``obj`` (arrays, dataclasses, containers, scalars) into the hash ``h``, exactly."""
    if obj is None:
        h.update(b"N")
    elif isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        h.update(f"A{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        h.update(f"D{type(obj).__name__}".encode())
        for f in dataclasses.fields(obj):
            if not f.name.startswith("_"):
                h.update(f.name.encode())
                _feed(h, getattr(obj, f.name))
    elif isinstance(obj, dict):
        h.update(f"M{len(obj)}".encode())
        for k in sorted(obj, key=repr):
            _feed(h, k)
            _feed(h, obj[k])
    elif isinstance(obj, (list, tuple)):
        h.update(f"L{len(obj)}".encode())
        for v in obj:
            _feed(h, v)
    elif isinstance(obj, (bool, int, float, str, np.generic)):
        h.update(f"S{type(obj).__name__}{obj!r}".encode())
    else:
        h.update(f"R{obj!r}".encode())


def _digest(*items) -> str:
    h = hashlib.blake2b(digest_size=8)
    _feed(h, items)
    return h.hexdigest()


def _encode(digests: list) -> str:
    """Run-length code of per-frame digests: ``"d*n d*n ..."``."""
    runs = []
    for d in digests:
        if runs and runs[-1][0] == d:
            runs[-1][1] += 1
        else:
            runs.append([d, 1])
    return " ".join(f"{d}*{n}" for d, n in runs)


def _decode(text: str) -> list:
    out = []
    for run in str(text).split():
        d, n = run.rsplit("*", 1)
        out.extend([d] * int(n))
    return out


def _snake_parts(s: TrackSnake, frames: range) -> dict:
    user = s.user
    users = sorted(user)
    parts = {
        f"user points of snake {s.name}": [],
        f"anchors of snake {s.name}": [],
        f"enable flags of snake {s.name}": [],
        f"settings of snake {s.name}": [],
    }
    names = list(parts)
    settings = _digest(s.params, s.translate, s.in_plane, s.out_of_plane)
    for f in frames:
        enabled = bool(s.enabled_at(f))
        active = enabled and users[0] <= f
        after = [u for u in users if u > f]
        nxt = after[0] if after and s.params.propagation == "interpolate" else None
        rf = s.reference_frame(f)
        parts[names[0]].append(
            _digest(
                user.get(f),
                nxt,
                None if nxt is None else user[nxt],
                rf if active else None,
                user[rf] if active else None,
            )
        )
        parts[names[1]].append(_digest(s.anchors_at(f) if active else None))
        parts[names[2]].append(_digest(enabled))
        parts[names[3]].append(_digest(settings, rf) if active else _digest(None))
    return parts


def _file_stamp(path) -> tuple | None:
    """``(path, size, mtime_ns)`` of a file (None: no file; a missing one is stamped so)."""
    if path is None:
        return None
    try:
        st = path.stat()
    except OSError:
        return (str(path), -1, -1)
    return (str(path), int(st.st_size), int(st.st_mtime_ns))


def input_record(inputs: TrackInputs, frames: range, plane: ImagePlane) -> dict:
    """The digests of everything a track of ``frames`` reads, per frame and per input part.

    Parameters
    ----------
    inputs : fauna_usd.stage.track_inputs.TrackInputs
    frames : range
        The frames tracked.
    plane : fauna_usd.projection.ImagePlane

    Returns
    -------
    dict
        ``{"version", "first", "last", "lastReset", "global": {part: digest},
        "frames": {part: run-length coded per-frame digests}}``; ``lastReset``
        is the last key or user-point frame in ``frames`` (``first - 1`` when none).
    """
    glob = {
        "the model": _digest(inputs.model, inputs.solve_options),
        "the plate settings": _digest(
            inputs.prep, inputs.plate_depth, plane.width, plane.height, plane.units_per_pixel
        ),
        "the snakes": _digest([s.name for s in inputs.snakes]),
    }
    parts = {}
    if inputs.model is not None:
        keys = KeyPoses(inputs.model.hierarchy, inputs.rotation_keys, inputs.translation_keys)
        # A frame's key prior also depends on how far it is beyond the keys (KeyPoses.beyond_scales).
        parts["key poses"] = [
            _digest(
                *keys.pose(f),
                *keys.beyond_scales(f, inputs.fps),
                keys.rotation_keyed_at(f),
                keys.translation_keyed_at(f),
            )
            for f in frames
        ]
    for s in inputs.snakes:
        parts.update(_snake_parts(s, frames))
    parts["mattes of the plate"] = [_digest(_file_stamp(inputs.mattes.get(f))) for f in frames]
    resets = reset_frames(inputs, frames)
    return {
        "version": VERSION,
        "first": int(frames.start),
        "last": int(frames.stop - 1),
        "lastReset": int(resets[-1]) if len(resets) else int(frames.start - 1),
        "global": glob,
        "frames": {k: _encode(v) for k, v in parts.items()},
    }


@dataclass
class Plan:
    """What a track re-tracks.

    Attributes
    ----------
    start : int or None
        First frame to track; None: nothing changed, nothing to track.
    full : bool
        Whether every frame is tracked (the layer is cleared first).
    reason : str
        Why, for the user ("user points of snake armL changed").
    """

    start: int | None
    full: bool
    reason: str


def plan(previous: dict | None, current: dict, *, options_changed: bool, two_way: bool) -> Plan:
    """Where to restart a track whose last run recorded ``previous`` (:func:`input_record`).

    Parameters
    ----------
    previous : dict or None
        The progress record of the last track (``fauna_usd.stage.solve_io.read_progress``),
        holding its ``inputs`` record; None when there is none.
    current : dict
        :func:`input_record` of the present inputs.
    options_changed : bool
        Whether the result-shaping track options differ from the recorded ones.
    two_way : bool
        A two-way track: a change before the last reset frame + 2 reaches the
        backward pass, whose results are blended into the forward ones
        before it; such a change means a full run.

    Returns
    -------
    Plan
    """
    first = current["first"]

    def full(why: str) -> Plan:
        return Plan(first, True, why)

    old = None if previous is None else previous.get("inputs")
    if not old:
        return full("no record of the last track's inputs")
    if not previous.get("complete", False):
        return full("the last track did not finish")
    if int(old.get("version", 0)) != VERSION:
        return full("the last track's record is of another version")
    if options_changed:
        return full("the track options changed")
    if (int(old["first"]), int(old["last"])) != (first, current["last"]):
        return full("the frame range changed")
    for part, d in current["global"].items():
        if dict(old["global"]).get(part) != d:
            return full(f"{part} changed")
    old_frames = dict(old["frames"])
    if set(old_frames) != set(current["frames"]):
        return full("the snakes changed")
    earliest, why = None, []
    for part, coded in current["frames"].items():
        a, b = _decode(old_frames[part]), _decode(coded)
        diff = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), None)
        if diff is None:
            continue
        f = first + diff
        if earliest is None or f < earliest:
            earliest, why = f, [part]
        elif f == earliest:
            why.append(part)
    if earliest is None:
        return Plan(None, False, "no input changed since the last track")
    # A snake switched on or off there reads (or stops reading) all its inputs: name the flag.
    flagged = {p[len("enable flags of ") :] for p in why if p.startswith("enable flags of ")}
    why = [
        p
        for p in why
        if p.startswith(("enable flags of ", "key poses")) or p.split(" of ", 1)[1] not in flagged
    ]
    reason = ", ".join(why) + " changed"
    last_reset = max(int(old["lastReset"]), int(current["lastReset"]))
    if two_way and earliest < last_reset + 2 and earliest > first:
        return full(
            f"{reason} at frame {earliest}; with --both-ways that reaches the backward "
            f"pass from frame {last_reset}"
        )
    return Plan(earliest, earliest == first, reason)
