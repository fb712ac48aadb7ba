"""FaunaSnake and FaunaImagePlane settings: reading them typed, authoring them."""

from __future__ import annotations

from pxr import Sdf, Usd

from ..contours.params import SnakeParams
from ..errors import InputError, StageError
from ..prep import PrepSettings
from . import values as V
from .snake_base import SNAKES_PATH, _get, _set_attr

_PREP = {
    "color": "fauna:prep:color",
    "median": "fauna:prep:median",
    "blur_sigma": "fauna:prep:blurSigma",
    "levels": "fauna:prep:levels",
    "gamma": "fauna:prep:gamma",
    "edges": "fauna:prep:edges",
    "canny_thresholds": "fauna:prep:cannyThresholds",
    "matte_weight": "fauna:prep:matteWeight",
}
_PARAMS = {
    "intensity": "fauna:weight:intensity",
    "hue": "fauna:weight:hue",
    "gravity": "fauna:weight:gravity",
    "gravity_direction": "fauna:gravityDirection",
    "length": "fauna:weight:length",
    "length_mode": "fauna:lengthMode",
    "angle": "fauna:weight:angle",
    "snap_iterations": "fauna:snapIterations",
    "rigid": "fauna:rigid",
    "propagation": "fauna:propagation",
    "side": "fauna:weight:side",
    "search": "fauna:searchBand",
    "keep_spacing": "fauna:keepSpacing",
    "side_width": "fauna:sideWidth",
    "side_sigma": "fauna:sideSigma",
    "inside_side": "fauna:insideSide",
    "flow_along": "fauna:flowAlong",
    "lost_threshold": "fauna:lostThreshold",
}

#: What each setting must be: "number", "integer", "pair" (two numbers), "flag" or "name".
_KINDS = {
    "color": "name",
    "median": "integer",
    "blur_sigma": "number",
    "levels": "pair",
    "gamma": "number",
    "edges": "name",
    "canny_thresholds": "pair",
    "matte_weight": "number",
    "intensity": "number",
    "hue": "number",
    "gravity": "number",
    "gravity_direction": "pair",
    "length": "number",
    "length_mode": "name",
    "angle": "number",
    "snap_iterations": "integer",
    "rigid": "flag",
    "propagation": "name",
    "side": "number",
    "search": "number",
    "keep_spacing": "flag",
    "side_width": "number",
    "side_sigma": "number",
    "inside_side": "name",
    "flow_along": "number",
    "lost_threshold": "number",
}


def _typed(prim: Usd.Prim, key: str, name: str):
    """The value of setting ``name`` as its kind, or StageError naming prim.attribute."""
    v = _get(prim, name)
    kind = _KINDS[key]
    where = f"{prim.GetPath()}.{name}"
    if kind == "pair":
        return tuple(float(x) for x in V.as_floats(prim.GetAttribute(name), v, (2,)))
    if kind == "name":
        if not isinstance(v, str):
            raise StageError(f"{where}: expected a name, found {v!r}")
        return str(v)
    if kind == "flag":
        if not isinstance(v, (bool, int)) or isinstance(v, float):
            raise StageError(f"{where}: expected true or false, found {v!r}")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise StageError(
            f"{where}: expected {'an integer' if kind == 'integer' else 'a number'}, found {v!r}"
        )
    return v


def prep_settings(plate_prim: Usd.Prim) -> PrepSettings:
    """The :class:`~fauna_usd.prep.PrepSettings` of a FaunaImagePlane prim."""
    values = {key: _typed(plate_prim, key, name) for key, name in _PREP.items()}
    try:
        return PrepSettings(**values)
    except InputError as exc:
        raise InputError(f"{plate_prim.GetPath()}: {exc}") from None


def snake_params(prim: Usd.Prim) -> SnakeParams:
    """The :class:`~fauna_usd.contours.SnakeParams` of a FaunaSnake prim."""
    values = {key: _typed(prim, key, name) for key, name in _PARAMS.items()}
    try:
        return SnakeParams(**values)
    except InputError as exc:
        raise InputError(f"{prim.GetPath()}: {exc}") from None


_PARAM_TYPES = {
    "side": Sdf.ValueTypeNames.Float,
    "side_width": Sdf.ValueTypeNames.Float,
    "side_sigma": Sdf.ValueTypeNames.Float,
    "inside_side": Sdf.ValueTypeNames.Token,
}


def set_snake_params(layer: Sdf.Layer, name: str, **values) -> None:
    """Author side parameters of snake ``name`` in ``layer`` (its spec must exist there).

    Keys: ``side`` (``fauna:weight:side``), ``side_width``, ``side_sigma``,
    ``inside_side`` (:class:`~fauna_usd.contours.SnakeParams` names), all uniform.
    """
    spec = layer.GetPrimAtPath(SNAKES_PATH.AppendChild(name))
    if spec is None:
        raise InputError(f"snake {name} has no spec in {layer.identifier}")
    bad = sorted(set(values) - set(_PARAM_TYPES))
    if bad:
        raise InputError(f"set_snake_params: unknown {bad}, expected some of {sorted(_PARAM_TYPES)}")
    SnakeParams(**values)  # validate
    with Sdf.ChangeBlock():
        for key, v in values.items():
            _set_attr(
                spec,
                _PARAMS[key],
                _PARAM_TYPES[key],
                str(v) if key == "inside_side" else float(v),
                variability=Sdf.VariabilityUniform,
            )
