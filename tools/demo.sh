#!/usr/bin/env bash
# Set up (tools/setup.sh) and run the main job on the bundled sample.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
export PYOPENGL_PLATFORM=egl
exec .venv/bin/fauna-usd demo "$@"
