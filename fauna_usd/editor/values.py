"""The editor's shared vocabulary: the layers it writes, prim folders, request checks.

The checks turn a request's JSON values into numpy arrays, names and integers, or raise
:class:`fauna_usd.errors.InputError` saying what was expected.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import InputError

#: Layers the page may write.
EDIT_LAYERS = ("setup", "corrections")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: Snakes' prim folder on the stage.
SNAKES = "/Shot/Snakes"
#: Their anchors' prim folder.
ANCHORS = "/Shot/Anchors"


class BusyError(InputError):
    """The shot is being written by another process (the lock's message) or a track runs."""


def _xy(v, what: str) -> np.ndarray:
    a = np.asarray(v, float).reshape(-1) if isinstance(v, (list, tuple)) else None
    if a is None or a.shape != (2,) or not np.all(np.isfinite(a)):
        raise InputError(f"{what}: {v!r}, expected [x, y] (two finite numbers, pixels)")
    return a


def _points(v, what: str = "points") -> np.ndarray:
    try:
        a = np.asarray(v, float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
        raise InputError(f"{what}: expected [[x, y], ...] (finite pixels)")
    return a


def _name(v) -> str:
    if not isinstance(v, str) or not _NAME.match(v):
        raise InputError(
            f"snake name {v!r}: expected letters, digits and underscores, not starting with a digit"
        )
    return v


def _int(v, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v:
        raise InputError(f"{what}: {v!r}, expected an integer")
    return int(v)
