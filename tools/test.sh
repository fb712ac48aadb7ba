#!/usr/bin/env bash
# Set up (tools/setup.sh) and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
export PYOPENGL_PLATFORM=egl
exec .venv/bin/python -m pytest -q "$@"
