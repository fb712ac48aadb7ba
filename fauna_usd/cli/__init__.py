"""The ``fauna-usd`` command: one entry point, one module per verb.

Every module ``fauna_usd/cli/<verb>.py`` (no leading underscore) is a verb:
it has ``main(argv=None) -> int`` and its docstring is its help. Errors
raised on purpose (:class:`fauna_usd.errors.FaunaError`) print as one line
naming what is wrong and exit 1.
"""
from __future__ import annotations

import importlib
import pkgutil
import sys

from ..errors import FaunaError


def verbs() -> dict:
    """``{verb name: module name}`` of every verb module."""
    out = {}
    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_"):
            out[info.name.replace("_", "-")] = f"{__name__}.{info.name}"
    return out


def _summary(modname: str) -> str:
    mod = importlib.import_module(modname)
    return (mod.__doc__ or "").strip().splitlines()[0] if mod.__doc__ else ""


def main(argv=None) -> int:
    """Dispatch ``fauna-usd VERB ...`` to the verb's ``main``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    table = verbs()
    if not argv or argv[0] in ("-h", "--help", "help"):
        print("usage: fauna-usd VERB [options]   (fauna-usd VERB --help for one verb)\n\nverbs:")
        for name in sorted(table):
            print(f"  {name:10s} {_summary(table[name])}")
        return 0
    if argv[0] in ("--version", "version"):
        from .. import __version__

        print(f"fauna_usd {__version__}")
        return 0
    verb = argv[0]
    if verb not in table:
        print(f"fauna-usd: unknown verb {verb!r}; verbs are: {', '.join(sorted(table))}",
              file=sys.stderr)
        return 1
    mod = importlib.import_module(table[verb])
    try:
        return int(mod.main(argv[1:]) or 0)
    except FaunaError as exc:
        print(f"fauna-usd {verb}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"fauna-usd {verb}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into head & co.
        return 0
