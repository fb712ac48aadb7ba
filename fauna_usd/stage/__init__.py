"""The thin USD layer: prims to numpy arrays and back. Only this package,
:mod:`fauna_usd.schema` and :mod:`fauna_usd.export` import ``pxr``.

Importing it registers fauna_usd's USD schema (:func:`fauna_usd.schema.register`,
idempotent); it raises :class:`fauna_usd.errors.SchemaError` when USD built its
schema registry before (a typed stage was opened first) and says what to do.
"""

from ..schema import register as _register_schema

_register_schema()
