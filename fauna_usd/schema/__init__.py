"""Registration of fauna_usd's codeless USD schemas.

The schema files in ``resources/`` are generated from ``schemas/schema.usda``
by ``tools/generate_schema.py``. They must be registered before USD builds
its schema registry, which it does once per process, the first time a stage
with typed prims is opened (or ``Usd.SchemaRegistry()`` is used): importing
:mod:`fauna_usd.stage` registers them. For usdview or a DCC, add
:func:`plugin_path` to ``PXR_PLUGINPATH_NAME`` instead.
"""

from __future__ import annotations

from pathlib import Path

_REGISTERED = False

#: Prim type names of the schema, one per concept of the paper.
TYPE_NAMES = ("FaunaModel", "FaunaSegment", "FaunaEllipsoid", "FaunaImagePlane", "FaunaSnake", "FaunaAnchors")


def plugin_path() -> Path:
    """Folder holding ``plugInfo.json`` and ``generatedSchema.usda``."""
    return Path(__file__).resolve().parent / "resources"


def register() -> None:
    """Register the schema plugin with USD's plugin registry (idempotent).

    Called by :mod:`fauna_usd.stage` on import. Registering works as long as
    USD has not built its schema registry yet; an empty or untyped stage
    opened earlier does not build it, a stage with typed prims does (then the
    plugin's types exist but have no prim definitions, and USD offers no way
    to rebuild the registry in the same process).

    Raises
    ------
    fauna_usd.errors.SchemaError
        When the fauna types have no prim definitions after registering,
        naming the plugin folder and the two ways out.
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
            f"fauna_usd schema types {', '.join(missing)} have no prim definitions after "
            f"registering {plugin_path()}: USD built its schema registry before (a stage "
            "with typed prims was opened, or Usd.SchemaRegistry() used, before "
            "fauna_usd.stage was imported) and never rebuilds it; import fauna_usd.stage "
            "before opening stages, or set "
            f"PXR_PLUGINPATH_NAME={plugin_path()} in the environment before starting Python"
        )
    _REGISTERED = True
