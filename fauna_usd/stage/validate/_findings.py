"""The :class:`Finding` record and the helpers every rule builds findings with."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: At most this many findings of one rule per prim attribute; then one summary finding.
MAX_PER_SITE = 5


@dataclass(frozen=True)
class Finding:
    """One validation result: ``severity`` is "error" or "warning".

    ``site`` is the prim or attribute path (or a layer for stage metadata);
    ``frame`` the time code of a time-sampled value, None otherwise.
    """

    severity: str
    rule: str
    site: str
    message: str
    frame: int | None = None

    def describe(self) -> str:
        """``[rule] site frame F: message``, without the severity."""
        at = "" if self.frame is None else f" frame {self.frame:g}"
        return f"[{self.rule}] {self.site}{at}: {self.message}"

    def __str__(self) -> str:
        return f"{self.severity}: {self.describe()}"


def _error(rule: str, site, message: str, frame=None) -> Finding:
    return Finding("error", rule, str(site), message, None if frame is None else int(frame))


def _finite(v) -> np.ndarray | None:
    """``v`` as a float array, or None when it is missing or not numeric."""
    if v is None:
        return None
    try:
        return np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return None


def _fmt(a) -> str:
    """``(0.1, 0, nan)``: an array as a short tuple of plain numbers."""
    a = np.ravel(a)
    if a.size == 1:
        return f"{float(a[0]):.6g}"
    return "(" + ", ".join(f"{float(x):.6g}" for x in a) + ")"


def _from_error(rule: str, prim_path, exc: Exception) -> Finding:
    """A finding from an error a reader raised: its attribute and frame taken from the message."""
    import re

    site, msg = str(prim_path), str(exc)
    if msg.startswith(site):
        msg = msg[len(site) :].lstrip(".: ")
    m = re.match(r"(fauna(?::\w+)+):\s+", msg)
    if m:
        site, msg = f"{site}.{m.group(1)}", msg[m.end() :]
    f = re.search(r"\bframe (-?\d+)\b", msg)
    return _error(rule, site, msg or str(exc), int(f.group(1)) if f else None)


def _capped(findings: list) -> list:
    """At most :data:`MAX_PER_SITE` findings per (rule, site), then one that counts the rest."""
    out, seen = [], {}
    for f in findings:
        k = (f.rule, f.site)
        seen[k] = seen.get(k, 0) + 1
        if seen[k] <= MAX_PER_SITE:
            out.append(f)
    for (rule, site), n in seen.items():
        if n > MAX_PER_SITE:
            out.append(_error(rule, site, f"{n - MAX_PER_SITE} more findings like those above"))
    return out
