"""Helpers shared by the verbs: argument parsers, checked value types and progress display.

Every option value is checked where argparse parses it, by one of the
``type=`` functions below: finite, positive where it must be, and bounded
above where a huge value would hang or exhaust memory. A bad value is an
argparse error: one line ``fauna-usd VERB: error: argument --opt: ...`` and
exit 1 (see :meth:`ArgumentParser.error`).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time

#: A value that starts like a negative number: ``-0.38,0,0``, ``-2,-1``, ``"-3,4 5,6"``, ``-.5``.
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` that takes values starting with a minus sign as typed.

    argparse reads ``--translate -0.38,0,0`` as an option ``-0.38,0,0`` and
    fails with "expected one argument" (it only recognises plain negative
    numbers like ``-40``). Before parsing, every option that takes a value and
    is followed by a token that starts like a negative number (``-``, an
    optional ``.``, a digit) is joined with it into ``--option=value``, the
    form argparse always accepted. No option of fauna-usd starts with a digit,
    so nothing else changes. Sub-parsers (``snake add`` ...) are of this class
    too and join their own options.
    """

    def parse_known_args(self, args=None, namespace=None):
        args = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(join_negative_values(self, args), namespace)

    def error(self, message):
        """One line ``PROG: error: MESSAGE`` on stderr and exit 1 (fauna-usd exits 0 or 1)."""
        message = " ".join(str(message).split())
        self.exit(1, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def join_negative_values(p: argparse.ArgumentParser, args: list) -> list:
    """``[..., "--by", "-2,-1", ...]`` -> ``[..., "--by=-2,-1", ...]`` for ``p``'s valued options."""
    out, k = [], 0
    while k < len(args):
        tok = args[k]
        if tok == "--":  # everything after is positional
            out.extend(args[k:])
            break
        action = _valued_action(p, tok)
        if action is not None and k + 1 < len(args) and _NEGATIVE_VALUE.match(args[k + 1]):
            out.append(f"{tok}={args[k + 1]}")
            k += 2
            continue
        out.append(tok)
        k += 1
    return out


def _valued_action(p: argparse.ArgumentParser, tok: str):
    """The action of option ``tok`` (exact or an unambiguous long prefix) if it takes one value."""
    if not tok.startswith("-") or "=" in tok or _NEGATIVE_VALUE.match(tok):
        return None
    acts = p._option_string_actions
    action = acts.get(tok)
    if action is None and tok.startswith("--") and p.allow_abbrev:
        hits = {acts[o] for o in acts if o.startswith(tok)}
        action = hits.pop() if len(hits) == 1 else None
    if action is None or action.nargs not in (None, 1, "?"):
        return None
    return action


# --- checked value types (argparse ``type=``) -------------------------------------------

#: Largest frame number (time code) any option accepts.
MAX_FRAME = 10_000_000
#: Largest |coordinate| of a world position or offset an option accepts, world units.
MAX_WORLD = 1e4
#: Largest |coordinate| of an image position or offset, pixels.
MAX_PIXELS = 1e6


def _bad(text, expected: str):
    return argparse.ArgumentTypeError(f"{text!r}: expected {expected}")


def _float(text, expected: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError, OverflowError):
        raise _bad(text, expected) from None
    if not math.isfinite(v):
        raise _bad(text, expected)
    return v


def _int(text, expected: str) -> int:
    try:
        return int(str(text).strip())
    except (TypeError, ValueError):
        raise _bad(text, expected) from None


def _num(v) -> str:
    return str(v) if isinstance(v, int) else f"{v:g}"


def _range_words(lo, hi, lo_open: bool) -> str:
    if lo is not None and hi is not None:
        return f"{'>' if lo_open else '>='} {_num(lo)} and <= {_num(hi)}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_num(lo)}"
    if hi is not None:
        return f"<= {_num(hi)}"
    return ""


def bounded_float(
    *,
    min: float | None = None,
    max: float | None = None,
    min_open: bool = False,
    what: str = "a finite number",
):
    """An argparse type: a finite float in ``[min, max]`` (``(min, max]`` with ``min_open``)."""
    rng = _range_words(min, max, min_open)
    expected = f"{what} {rng}".strip()

    def parse(text) -> float:
        v = _float(text, expected)
        if (min is not None and (v <= min if min_open else v < min)) or (max is not None and v > max):
            raise _bad(text, expected)
        return v

    parse.__name__ = "float"
    return parse


def finite_float(text) -> float:
    """An argparse type: any finite float (``nan``, ``inf`` refused)."""
    return _float(text, "a finite number")


def positive_float(*, max: float):
    """An argparse type: a finite float > 0 and <= ``max``."""
    return bounded_float(min=0.0, max=max, min_open=True, what="a positive number")


def nonneg_float(*, max: float):
    """An argparse type: a finite float >= 0 and <= ``max``."""
    return bounded_float(min=0.0, max=max, what="a number")


def bounded_int(*, min: int | None = None, max: int | None = None, what: str = "an integer"):
    """An argparse type: an int in ``[min, max]``."""
    expected = f"{what} {_range_words(min, max, False)}".strip()

    def parse(text) -> int:
        v = _int(text, expected)
        if (min is not None and v < min) or (max is not None and v > max):
            raise _bad(text, expected)
        return v

    parse.__name__ = "int"
    return parse


def positive_int(*, max: int):
    """An argparse type: an int >= 1 and <= ``max``."""
    return bounded_int(min=1, max=max, what="a positive integer")


def nonneg_int(*, max: int):
    """An argparse type: an int >= 0 and <= ``max``."""
    return bounded_int(min=0, max=max, what="an integer")


#: An argparse type: a frame number (time code), ``|F| <= MAX_FRAME``; the shot checks its range.
frame_number = bounded_int(min=-MAX_FRAME, max=MAX_FRAME, what="a frame number")


def frame_range(text) -> tuple[int, int]:
    """An argparse type: ``"A:B"``, inclusive, ``A <= B``, frame numbers."""
    expected = "A:B with integer frames"
    parts = str(text).split(":")
    if len(parts) != 2:
        raise _bad(text, expected)
    try:
        a, b = (_int(v, expected) for v in parts)
    except argparse.ArgumentTypeError:
        raise _bad(text, expected) from None
    if b < a:
        raise argparse.ArgumentTypeError(f"{text!r}: the last frame comes before the first")
    if not (-MAX_FRAME <= a and b <= MAX_FRAME):
        raise _bad(text, f"frames within +-{MAX_FRAME}")
    return a, b


def float_tuple(n: int, *, max_abs: float, what: str):
    """An argparse type: ``n`` comma-separated finite floats, each ``|v| <= max_abs``."""
    expected = f"{n} comma-separated finite numbers ({what}), each within +-{max_abs:g}"

    def parse(text) -> tuple:
        parts = str(text).replace(" ", "").split(",")
        if len(parts) != n:
            raise _bad(text, expected)
        try:
            v = tuple(_float(p, expected) for p in parts)
        except argparse.ArgumentTypeError:
            raise _bad(text, expected) from None
        if any(abs(x) > max_abs for x in v):
            raise _bad(text, expected)
        return v

    parse.__name__ = "tuple"
    return parse


def name_arg(text) -> str:
    """An argparse type: a non-empty name with no whitespace or control characters."""
    s = str(text)
    if not s or s != s.strip() or any(c.isspace() or not c.isprintable() for c in s):
        raise _bad(text, "a name without spaces")
    return s


def name_list(text) -> list:
    """An argparse type: comma-separated names (``a,b,c``), at least one."""
    names = [s.strip() for s in str(text).split(",") if s.strip()]
    if not names:
        raise _bad(text, "comma-separated names a,b,...")
    return [name_arg(s) for s in names]


def path_text(text) -> str:
    """An argparse type: a non-empty path (no NUL byte; the file is checked where it is used)."""
    s = str(text)
    if not s or "\0" in s:
        raise _bad(text, "a path")
    return s


def parser(module_name: str, doc: str) -> ArgumentParser:
    """An ArgumentParser for verb ``fauna-usd <verb>`` with the module docstring as help."""
    verb = module_name.rsplit(".", 1)[-1].replace("_", "-")
    lines = (doc or "").strip().splitlines()
    return ArgumentParser(
        prog=f"fauna-usd {verb}",
        description=lines[0] if lines else None,
        epilog="\n".join(lines[1:]).strip("\n").rstrip() or None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_shot(p: argparse.ArgumentParser) -> None:
    p.add_argument("shot", metavar="SHOT", type=path_text, help="shot folder or its shot.usda")


def add_layer(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--layer",
        choices=("setup", "corrections"),
        default="setup",
        help="layer that receives the edit (default: setup)",
    )


class Progress:
    """A one-line progress bar on stderr with frames per second.

    Call with ``(done, total)``; ``total`` may be None when unknown.
    """

    def __init__(self, label: str, stream=None):
        self.label = label
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -1.0

    def __call__(self, done: int, total: int | None = None, extra: str = "") -> None:
        now = time.perf_counter()
        final = total is not None and done >= total
        if not final and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        rate = done / max(now - self.t0, 1e-9)
        if total:
            n = 30
            fill = int(n * done / total)
            bar = "#" * fill + "-" * (n - fill)
            text = f"{self.label} [{bar}] {done}/{total} {rate:5.1f} fps {extra}"
        else:
            text = f"{self.label} {done} {rate:5.1f} fps {extra}"
        end = "\n" if (final or not self.tty) else ""
        self.stream.write(("\r" if self.tty else "") + text + end)
        self.stream.flush()
