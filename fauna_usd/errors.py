"""Exceptions raised by fauna_usd: one root, subclasses a caller can act on."""


class FaunaError(Exception):
    """Root of every error fauna_usd raises on purpose.

    Messages name the prim, attribute, file or frame, what was found and what
    was expected; the CLI prints them as one line and exits 1.
    """


class InputError(FaunaError, ValueError):
    """A value given by the user (argument, point list, frame) is invalid."""


class PlateError(FaunaError):
    """A plate (image sequence or video) is missing, unreadable or inconsistent."""


class StageError(FaunaError):
    """A shot stage, prim or attribute is missing or malformed."""


class SchemaError(FaunaError):
    """The fauna_usd USD schemas are not registered or out of date."""


class SolveError(FaunaError):
    """The pose solver received inconsistent inputs."""
