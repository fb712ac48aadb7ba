"""The ``fauna-usd`` command: one entry point, one module per verb.

Every module ``fauna_usd/cli/<verb>.py`` (no leading underscore) is a verb:
it has ``main(argv=None) -> int`` and its docstring is its help.

One boundary (:func:`run_verb`): every expected failure prints as one line
``fauna-usd VERB: error: ...`` and exits 1 -- errors raised on purpose
(:class:`fauna_usd.errors.FaunaError`; the stage layer turns USD's own
errors into :class:`~fauna_usd.errors.StageError`), I/O (missing file,
permission denied, disk full, read-only), input nested too deeply
(RecursionError), a singular system from hostile numbers (LinAlgError) and
memory exhaustion. A bad option value is an argparse error: one line, exit 1.
Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import numpy as np

from ..errors import FaunaError

#: Failures a user can cause and fix; everything else is a bug and keeps its traceback.
EXPECTED_ERRORS = (FaunaError, OSError, RecursionError, np.linalg.LinAlgError, MemoryError)


def describe(exc: BaseException) -> str:
    """One line for an expected failure: what failed, on which file, why."""
    if isinstance(exc, FaunaError):
        text = str(exc)
    elif isinstance(exc, OSError):
        what = exc.strerror or str(exc) or type(exc).__name__
        files = [f for f in (exc.filename, getattr(exc, "filename2", None)) if f]
        text = f"{' -> '.join(map(str, files))}: {what}" if files else what
    elif isinstance(exc, RecursionError):
        text = f"input nested too deeply to read ({exc})"
    elif isinstance(exc, np.linalg.LinAlgError):
        text = f"numerical failure on the shot's values ({exc}); run fauna-usd validate"
    elif isinstance(exc, MemoryError):
        text = "out of memory (an input or option value is too large)"
    else:
        text = f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def run_verb(verb: str, fn, argv) -> int:
    """Run ``fn(argv)`` (a verb's ``main``) inside the one error boundary; the exit code."""
    try:
        return int(fn(argv) or 0)
    except BrokenPipeError:  # output piped into head & co.
        return 0
    except EXPECTED_ERRORS as exc:
        print(f"fauna-usd {verb}: error: {describe(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"fauna-usd {verb}: interrupted", file=sys.stderr)
        return 130
    # Any other exception is a bug: it propagates with its traceback, on purpose.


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
        print(f"fauna-usd: unknown verb {verb!r}; verbs are: {', '.join(sorted(table))}", file=sys.stderr)
        return 1
    mod = importlib.import_module(table[verb])
    return run_verb(verb, mod.main, argv[1:])
