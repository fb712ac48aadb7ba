#!/usr/bin/env bash
# Set up (tools/setup.sh), check lint and format with ruff (pyproject.toml), run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/ruff check .
.venv/bin/ruff format --check .
export PYOPENGL_PLATFORM=egl
exec .venv/bin/python -m pytest -q "$@"
