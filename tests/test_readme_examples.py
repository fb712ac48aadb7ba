"""Every ``fauna-usd`` command in README.md's ``bash`` blocks runs, in order, as a user would type it.

The commands run as subprocesses in one working folder holding what they name
(the workspace of :mod:`test_help_examples`: ``plates/f.0001.png`` ..,
``clip.mp4``, ``take.bvh``), one after another in README order, so the
workflow section is exercised as the walk-through it is. ``a ; b`` runs both;
text after `` # `` is a comment; ``[optional]`` groups are dropped. A
placeholder left in a command (``SHOT``, ``A:B``) fails the test: README
examples stay concrete.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from conftest import run_cli
from test_help_examples import _PLACEHOLDER, _workspace

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_commands(text: str) -> list[list[str]]:
    """The ``fauna-usd`` commands of the ``bash`` blocks of ``text``, as argument lists."""
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = re.split(r"\s+#\s", line.strip(), maxsplit=1)[0]
            for part in line.split(" ; "):
                part = part.strip()
                if not part.startswith("fauna-usd "):
                    continue
                while re.search(r"\[[^\[\]]*\]", part):
                    part = re.sub(r"\s*\[[^\[\]]*\]", "", part)
                out.append(shlex.split(part)[1:])
    return out


def test_readme_commands_parse():
    text = (
        "x\n```bash\nfauna-usd info s ; fauna-usd validate s  # both\nls\n"
        "fauna-usd track s [--frames A:B]\n```\n```python\nfauna-usd no\n```\n"
    )
    assert readme_commands(text) == [["info", "s"], ["validate", "s"], ["track", "s"]]


def test_every_readme_command_runs(tmp_path):
    _workspace(tmp_path)
    cmds = readme_commands(README.read_text())
    assert len(cmds) >= 15, cmds
    failed = []
    for args in cmds:
        line = "fauna-usd " + shlex.join(args)
        left = [a for a in args if _PLACEHOLDER.match(a)]
        if left:
            failed.append(f"{line}\n  placeholder(s) {left} left in a README example")
            continue
        proc = run_cli(*args, cwd=tmp_path)
        if proc.returncode != 0:
            failed.append(f"{line}\n  exit {proc.returncode}\n{proc.stdout[-1500:]}\n{proc.stderr[-1500:]}")
    assert not failed, f"{len(failed)} of {len(cmds)} README commands failed:\n" + "\n".join(failed)
