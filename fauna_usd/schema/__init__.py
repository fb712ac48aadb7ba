"""Registration of fauna_usd's codeless USD schemas.

The schema files in ``resources/`` are generated from ``schemas/schema.usda``
by ``tools/generate_schema.py``. They must be registered before the first
stage is opened: importing :mod:`fauna_usd` does it. For usdview or a DCC,
add :func:`plugin_path` to ``PXR_PLUGINPATH_NAME`` instead.
"""
from __future__ import annotations

from pathlib import Path

_REGISTERED = False

#: Prim type names of the schema, one per concept of the paper.
TYPE_NAMES = ("FaunaModel", "FaunaSegment", "FaunaEllipsoid", "FaunaImagePlane",
              "FaunaSnake", "FaunaAnchors")


def plugin_path() -> Path:
    """Folder holding ``plugInfo.json`` and ``generatedSchema.usda``."""
    return Path(__file__).resolve().parent / "resources"


def register() -> None:
    """Register the schema plugin with USD's plugin registry (idempotent).

    Raises
    ------
    fauna_usd.errors.SchemaError
        When the plugin cannot be registered or its types are unknown
        afterwards (for example when a stage was opened before import and
        USD's schema registry is already frozen).
    """
    global _REGISTERED
    if _REGISTERED:
        return
    from pxr import Plug, Usd

    from ..errors import SchemaError

    Plug.Registry().RegisterPlugins(str(plugin_path()))
    reg = Usd.SchemaRegistry()
    missing = [t for t in TYPE_NAMES if reg.FindConcretePrimDefinition(t) is None]
    if missing:
        raise SchemaError(
            f"fauna_usd schema types {missing} are not registered from {plugin_path()}: "
            "import fauna_usd before opening any stage, or set "
            f"PXR_PLUGINPATH_NAME={plugin_path()}")
    _REGISTERED = True
