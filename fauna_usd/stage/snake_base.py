"""FaunaSnake prims: where they live, finding them, and Sdf spec helpers.

Shared by the other ``snake_*`` modules; the public entry is
:mod:`fauna_usd.stage.snakes`.
"""

from __future__ import annotations

from pxr import Sdf, Usd

from ..errors import InputError, StageError

SNAKES_PATH = Sdf.Path("/Shot/Snakes")
SNAKE_TYPE = "FaunaSnake"
#: Width of the drawn curves, in plate pixels.
CURVE_WIDTH_PIXELS = 1.5
#: How far in front of the plate the drawn curves float, in plate pixels.
FRONT_PIXELS = 2.0


def _get(prim: Usd.Prim, name: str):
    attr = prim.GetAttribute(name)
    if not attr:
        raise StageError(
            f"{prim.GetPath()}: no attribute {name}; is the fauna_usd schema "
            "registered (import fauna_usd.stage before opening the stage)?"
        )
    return attr.Get()


def _frame_of(prim, t) -> int:
    f = int(round(t))
    if abs(f - t) > 1e-6:
        raise StageError(f"{prim.GetPath()}: sample at time code {t}, expected whole frames")
    return f


def snake_prims(stage: Usd.Stage) -> list[Usd.Prim]:
    """Defined FaunaSnake prims under /Shot/Snakes, in name order."""
    parent = stage.GetPrimAtPath(SNAKES_PATH)
    if not parent:
        return []
    return sorted(
        (p for p in parent.GetChildren() if p.IsDefined() and p.GetTypeName() == SNAKE_TYPE),
        key=lambda p: p.GetName(),
    )


def find_snake(stage: Usd.Stage, name: str) -> Usd.Prim:
    """The FaunaSnake named ``name``; InputError listing the known names if none."""
    prims = snake_prims(stage)
    for p in prims:
        if p.GetName() == name:
            return p
    known = ", ".join(p.GetName() for p in prims) or "none"
    raise InputError(f"no snake named {name!r} under {SNAKES_PATH} (snakes: {known})")


def point_count(prim: Usd.Prim) -> int | None:
    """The snake's number of points, from its curveVertexCounts (None if unset)."""
    counts = prim.GetAttribute("curveVertexCounts").Get()
    return int(counts[0]) if counts else None


def _ensure_prim(layer: Sdf.Layer, path: Sdf.Path, specifier, type_name: str = "") -> Sdf.PrimSpec:
    spec = layer.GetPrimAtPath(path)
    if spec is None:
        spec = Sdf.CreatePrimInLayer(layer, path)
        spec.specifier = specifier
        if type_name:
            spec.typeName = type_name
    return spec


def _set_attr(
    spec: Sdf.PrimSpec, name: str, type_name, value=None, *, variability=Sdf.VariabilityVarying
) -> Sdf.AttributeSpec:
    attr = spec.attributes[name] if name in spec.attributes else None
    if attr is None:
        attr = Sdf.AttributeSpec(spec, name, type_name, variability)
    if value is not None:
        attr.default = value
    return attr
