#!/usr/bin/env python3
"""Regenerate the built-in model assets ``fauna_usd/models/*.usda`` from their
Python definitions in ``fauna_usd/models/__init__.py``.

Usage::

    python tools/build_models.py           # rewrite the assets
    python tools/build_models.py --check   # exit 1 when an asset is stale
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import fauna_usd.stage  # noqa: F401  (registers the schemas)
from fauna_usd.models import ASSET_DIR, BUILTIN, builtin_model
from fauna_usd.stage.model_io import write_model_asset


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    stale = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in BUILTIN:
            out = Path(tmp) / f"{name}.usda"
            write_model_asset(builtin_model(name), out)
            target = ASSET_DIR / f"{name}.usda"
            if args.check:
                if not target.exists() or target.read_text() != out.read_text():
                    stale.append(str(target))
            else:
                target.write_text(out.read_text())
                print(f"wrote {target}")
    if stale:
        print(f"stale model assets: {', '.join(stale)}; run python tools/build_models.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
