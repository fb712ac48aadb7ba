#!/usr/bin/env bash
# Set up (tools/setup.sh), check lint and format with ruff (pyproject.toml), run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/ruff check .
.venv/bin/ruff format --check .
export PYOPENGL_PLATFORM=egl
# Two test processes (pytest-xdist; CI and developers have 2 cores). --dist loadfile keeps a
# file's tests in one process, so a module's shared fixtures (a tracked shot) are made once.
exec .venv/bin/python -m pytest -q -n 2 --dist loadfile "$@"
