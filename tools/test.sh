#!/usr/bin/env bash
# Set up (tools/setup.sh), check lint and format with ruff (pyproject.toml), run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
.venv/bin/ruff check .
.venv/bin/ruff format --check .
export PYOPENGL_PLATFORM=egl
# The two test processes keep both cores busy: a two-way track inside a test runs in its own
# process (no second one for its backward pass, TrackOptions.jobs). The tests of that second
# process ask for it themselves (tests/test_backward_pass.py).
export FAUNA_USD_TRACK_JOBS=1
# Two test processes (pytest-xdist; CI and developers have 2 cores). --dist loadfile keeps a
# file's tests in one process, so a module's shared fixtures (a tracked shot) are made once.
exec .venv/bin/python -m pytest -q -n 2 --dist loadfile "$@"
