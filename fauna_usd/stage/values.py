"""Typed reads of attribute values: what a reader expects, or a StageError naming prim.attribute.

A layer may hold any value under any attribute (a string where a float3 is
expected, a float2 for a float3, an empty array). The readers here convert a
value to the numpy shape a reader needs and otherwise raise
:class:`~fauna_usd.errors.StageError` naming ``prim.attribute``, what was found
and what was expected, so no reader fails with a bare TypeError or ValueError.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Usd

from ..errors import StageError

_QUATS = (Gf.Quatf, Gf.Quatd, Gf.Quath)
#: The default time code (an attribute's default value).
DEFAULT = Usd.TimeCode.Default()


def _where(attr) -> str:
    return f"{attr.GetPrim().GetPath()}.{attr.GetName()}"


def _found(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def get(attr, time=DEFAULT):
    """``attr.Get(time)``, or None for an invalid attribute."""
    return attr.Get(time) if attr else None


def as_floats(attr, value, shape: tuple, *, what: str = None) -> np.ndarray:
    """``value`` of ``attr`` as a float array of ``shape`` (``-1`` for any length)."""
    expected = what or (f"{shape[-1]} numbers" if shape and shape[-1] != -1 else "numbers")
    if isinstance(value, (str, bytes)) or value is None:
        raise StageError(f"{_where(attr)}: expected {expected}, found {_found(value)}")
    try:
        if isinstance(value, _QUATS):
            im = value.GetImaginary()
            arr = np.array([im[0], im[1], im[2], value.GetReal()], float)
        else:
            arr = np.array(value, dtype=float)
        return arr.reshape(shape)
    except (TypeError, ValueError):
        raise StageError(f"{_where(attr)}: expected {expected}, found {_found(value)}") from None


def read_floats(attr, shape: tuple, time=DEFAULT, *, what: str = None) -> np.ndarray:
    """The value of ``attr`` at ``time`` as floats of ``shape``; StageError when it has none."""
    return as_floats(attr, get(attr, time), shape, what=what)


def read_float(attr, time=DEFAULT) -> float:
    """A scalar number."""
    return float(as_floats(attr, get(attr, time), (), what="a number"))


def read_quat(attr, time=DEFAULT) -> np.ndarray:
    """A quaternion as ``(x, y, z, w)``."""
    value = get(attr, time)
    if not isinstance(value, _QUATS):
        raise StageError(f"{_where(attr)}: expected a quaternion, found {_found(value)}")
    return as_floats(attr, value, (4,))


def read_text(attr, default: str = "", time=DEFAULT) -> str:
    """A token or string; ``default`` when unauthored or empty."""
    value = get(attr, time)
    if value is None or value == "":
        return default
    if not isinstance(value, str):
        raise StageError(f"{_where(attr)}: expected a name, found {_found(value)}")
    return value
