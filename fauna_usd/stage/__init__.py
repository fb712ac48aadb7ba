"""The thin USD layer: prims to numpy arrays and back. Only this package,
:mod:`fauna_usd.schema` and :mod:`fauna_usd.export` import ``pxr``."""
