"""Helpers shared by the verbs: argument parsers and progress display."""
from __future__ import annotations

import argparse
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


def parser(module_name: str, doc: str) -> ArgumentParser:
    """An ArgumentParser for verb ``fauna-usd <verb>`` with the module docstring as help."""
    verb = module_name.rsplit(".", 1)[-1].replace("_", "-")
    lines = (doc or "").strip().splitlines()
    return ArgumentParser(
        prog=f"fauna-usd {verb}", description=lines[0] if lines else None,
        epilog="\n".join(lines[1:]).strip("\n").rstrip() or None,
        formatter_class=argparse.RawDescriptionHelpFormatter)


def add_shot(p: argparse.ArgumentParser) -> None:
    p.add_argument("shot", metavar="SHOT", help="shot folder or its shot.usda")


def add_layer(p: argparse.ArgumentParser) -> None:
    p.add_argument("--layer", choices=("setup", "corrections"), default="setup",
                   help="layer that receives the edit (default: setup)")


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
