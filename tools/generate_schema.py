#!/usr/bin/env python3
"""Generate fauna_usd's codeless schema files from ``schemas/schema.usda``.

Runs ``python -m pxr.Usd.usdGenSchema`` into a temporary folder, makes the
``plugInfo.json`` it writes usable from a Python package (resource paths
``"."`` and no ``LibraryPath``, otherwise every fallback reads back as None),
and copies ``generatedSchema.usda`` and ``plugInfo.json`` into
``fauna_usd/schema/resources/``.

Usage::

    python tools/generate_schema.py           # regenerate the shipped files
    python tools/generate_schema.py --check   # exit 1 if they are out of date
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "schemas" / "schema.usda"
SHIPPED = ROOT / "fauna_usd" / "schema" / "resources"
FILES = ("generatedSchema.usda", "plugInfo.json")


def generate(out_dir: Path) -> None:
    """Write the generated files for :data:`SOURCE` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [sys.executable, "-m", "pxr.Usd.usdGenSchema", "-q", str(SOURCE), str(out_dir)],
        check=True,
    )
    plug_path = out_dir / "plugInfo.json"
    text = plug_path.read_text()
    # plugInfo.json allows '#' comments; json does not: strip them first.
    text = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
    info = json.loads(text)
    for plugin in info["Plugins"]:
        plugin.pop("LibraryPath", None)
        plugin["Root"] = "."
        plugin["ResourcePath"] = "."
        plugin["Type"] = "resource"
    plug_path.write_text(json.dumps(info, indent=4, sort_keys=True) + "\n")
    gen = out_dir / "generatedSchema.usda"
    # usdGenSchema stamps nothing variable today; normalise trailing space anyway.
    gen.write_text(re.sub(r"[ \t]+\n", "\n", gen.read_text()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare, exit 1 when stale")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)
        generate(tmp_dir)
        if args.check:
            stale = [
                f
                for f in FILES
                if not (SHIPPED / f).exists() or (SHIPPED / f).read_text() != (tmp_dir / f).read_text()
            ]
            if stale:
                print(
                    f"stale generated schema files: {', '.join(stale)}; run python tools/generate_schema.py",
                    file=sys.stderr,
                )
                return 1
            return 0
        SHIPPED.mkdir(parents=True, exist_ok=True)
        for f in FILES:
            shutil.copyfile(tmp_dir / f, SHIPPED / f)
    print(f"wrote {', '.join(str(SHIPPED / f) for f in FILES)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
