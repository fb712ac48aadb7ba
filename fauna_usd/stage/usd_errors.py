"""USD's own errors (``pxr.Tf.ErrorException``) as :class:`fauna_usd.errors.StageError`.

USD raises ``Tf.ErrorException`` when a layer cannot be parsed (a truncated
shot.usda), a file is missing (``Usd.Stage.Open`` of a --truth that is not
there) or a save fails (read-only folder, full disk). The stage layer wraps
every open and save in :func:`usd_errors`, so callers outside it (the CLI)
see one error class they know, with a one-line message naming the file.
"""

from __future__ import annotations

import contextlib
import re

from pxr import Tf

from ..errors import StageError

#: The source location before each of USD's messages: ``Error in 'Func' at line N in file F : ``.
_LOCATION = re.compile(r"Error in '[^']*' at line \d+ in file [^\n]*? : ")


def usd_message(exc: BaseException) -> str:
    """The messages of a ``Tf.ErrorException`` on one line, without USD's source locations."""
    found = []
    for part in _LOCATION.split(str(exc)):
        text = part.strip()
        if len(text) >= 2 and text[0] == text[-1] == "'":
            text = text[1:-1]
        text = " ".join(text.split())
        if text and text not in found:
            found.append(text)
    return "; ".join(found) or type(exc).__name__


@contextlib.contextmanager
def usd_errors(what: str, cls: type = StageError):
    """Turn a ``Tf.ErrorException`` raised inside into ``cls(f"{what}: {USD's message}")``."""
    try:
        yield
    except Tf.ErrorException as exc:
        raise cls(f"{what}: {usd_message(exc)}") from None
