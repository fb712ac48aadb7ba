"""Helpers shared by the verbs: argument parsers and progress display."""
from __future__ import annotations

import argparse
import sys
import time


def parser(module_name: str, doc: str) -> argparse.ArgumentParser:
    """An ArgumentParser for verb ``fauna-usd <verb>`` with the module docstring as help."""
    verb = module_name.rsplit(".", 1)[-1].replace("_", "-")
    lines = (doc or "").strip().splitlines()
    return argparse.ArgumentParser(
        prog=f"fauna-usd {verb}", description=lines[0] if lines else None,
        epilog="\n".join(lines[1:]).strip() or None,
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
