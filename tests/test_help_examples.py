"""Every command example in every verb's ``--help`` runs, as a user would type it.

An example is a help line that starts with ``fauna-usd `` (after its
indentation). The test runs them all, verb after verb in workflow order, as
subprocesses in one working folder that holds what the examples name:

- ``plates/f.0001.png`` .. ``f.0012.png`` (320x240), which the ingest
  examples turn into ``shots/sh010`` and the other verbs then use;
- ``roto/m.0001.png`` .. ``m.0012.png``, mattes of those plates (for ``--mattes``);
- ``clip.mp4``, a 16-frame video;
- ``take.bvh``, a 24-frame clip of the built-in human's own skeleton (so
  ``key --from-bvh`` accepts it and ``synth`` renders the human).

Text after `` # `` is a comment. A usage line with placeholders is run in its
shortest form: ``[optional]`` groups dropped and ``SHOT`` replaced by
``shots/sh010``; any other placeholder left (``F``, ``A:B``, ``OUT.usda``) fails
the test, so examples stay concrete. Every example must exit 0.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import re
import shlex
import time

import numpy as np
import pytest
from conftest import run_cli, write_plates

#: Verbs in the order a shot is made; a verb missing here runs last.
ORDER = [
    "ingest",
    "info",
    "validate",
    "matte",
    "key",
    "snake",
    "snake-auto",
    "anchor",
    "track",
    "filter",
    "export",
    "preview",
    "synth",
    "eval",
    "demo",
]
SHOT = "shots/sh010"
_PLACEHOLDER = re.compile(r"^[A-Z][A-Z_]*(?:[:.,][A-Za-z_]+)*$")


def examples(help_text: str) -> list[list[str]]:
    """The command examples of one ``--help`` text, as argument lists without ``fauna-usd``."""
    out = []
    for line in help_text.splitlines():
        line = line.strip()
        if not line.startswith("fauna-usd "):
            continue
        line = re.split(r"\s+#\s", line, maxsplit=1)[0]
        while re.search(r"\[[^\[\]]*\]", line):
            line = re.sub(r"\s*\[[^\[\]]*\]", "", line)
        args = [SHOT if a == "SHOT" else a for a in shlex.split(line)[1:]]
        out.append(args)
    return out


def test_examples_parse():
    text = """usage: fauna-usd x
  fauna-usd ingest plates/f.####.png --out shots/a   # a comment
  fauna-usd track SHOT [--frames A:B] [--resume]
      [--checkpoint-every N]
  fauna-usd snake add SHOT --points "1,2 3,4"
 (`fauna-usd info` prints it)
"""
    assert examples(text) == [
        ["ingest", "plates/f.####.png", "--out", "shots/a"],
        ["track", SHOT],
        ["snake", "add", SHOT, "--points", "1,2 3,4"],
    ]


def help_text(*argv: str) -> str:
    """What ``fauna-usd ARGV --help`` prints (in-process: the examples themselves run as subprocesses)."""
    from fauna_usd.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit) as exit_:
        main([*argv, "--help"])
    assert exit_.value.code in (0, None), argv
    return buf.getvalue()


def _verbs() -> list[str]:
    from fauna_usd.cli import verbs

    names = list(verbs())
    return [v for v in ORDER if v in names] + sorted(v for v in names if v not in ORDER)


def _workspace(tmp_path) -> None:
    import cv2

    from fauna_usd import rotations as rot
    from fauna_usd.export.bvh import export_bvh
    from fauna_usd.models import builtin_model

    write_plates(tmp_path / "plates", 12, size=(320, 240))
    from fauna_usd.mattes import write_matte

    (tmp_path / "roto").mkdir()
    yy, xx = np.mgrid[0:240, 0:320]
    for k in range(12):  # the disc write_plates draws
        disc = (xx - (320 * 0.3 + k)) ** 2 + (yy - 120) ** 2 < 60**2
        write_matte(tmp_path / "roto" / f"m.{k + 1:04d}.png", disc.astype(np.float32))
    video = cv2.VideoWriter(str(tmp_path / "clip.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 24, (64, 48))
    for k in range(16):
        video.write(np.full((48, 64, 3), 10 * k, np.uint8))
    video.release()
    human = builtin_model("human")
    h = human.hierarchy
    t = np.linspace(0, 1, 24)
    euler = np.zeros((24, len(h), 3))
    for name, amp in (
        ("upperArmL", 40),
        ("upperArmR", -40),
        ("thighL", 20),
        ("thighR", -20),
        ("lowerArmL", 30),
        ("shinR", 25),
    ):
        euler[:, h.index(name), 2 if "Arm" in name else 0] = amp * np.sin(2 * np.pi * t)
    trans = h.rest_offsets[0] + np.outer(t, [0.2, 0.0, 0.0])
    export_bvh(human, trans, rot.from_euler_xyz(euler), tmp_path / "take.bvh", fps=24.0)


def test_every_help_example_runs(tmp_path):
    _workspace(tmp_path)
    ran, failed, empty = [], [], []
    t0 = time.perf_counter()
    for verb in _verbs():
        helps = [help_text(verb)]
        if verb == "snake":  # its actions' own help, too
            helps += [
                help_text("snake", action) for action in ("add", "move", "snap", "list", "remove", "points")
            ]
        cmds = [c for text in helps for c in examples(text)]
        if not cmds:
            empty.append(verb)
        for args in cmds:
            left = [a for a in args if _PLACEHOLDER.match(a)]
            line = "fauna-usd " + shlex.join(args)
            if left:
                failed.append(f"{line}\n  placeholder(s) {left} left in a --help example")
                continue
            proc = run_cli(*args, cwd=tmp_path)
            ran.append(line)
            if proc.returncode != 0:
                failed.append(
                    f"{line}\n  exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
                )
    assert not failed, f"{len(failed)} of {len(ran)} --help examples failed:\n" + "\n".join(failed)
    assert not empty, f"verbs whose --help has no example: {empty}"
    assert len(ran) >= 30, ran
    print(f"{len(ran)} --help examples in {time.perf_counter() - t0:.0f} s")


@pytest.mark.parametrize("verb", ["key", "snake-auto"])
def test_examples_name_real_segments(verb):
    """Segment names in the examples are the built-in human's."""
    from fauna_usd.models import builtin_model

    names = set(builtin_model("human").hierarchy.names)
    text = help_text(verb)
    used = set()
    for args in examples(text):
        for opt, val in itertools.pairwise(args):
            if opt == "--segment":
                used.add(val)
            elif opt == "--segments":
                used |= set(val.split(","))
    assert used and used <= names, used - names
