#!/usr/bin/env bash
# Set up fauna_usd on a fresh Debian machine: offscreen-GL (EGL) system packages and
# chromium (the editor's browser tests) when missing, a virtual environment in .venv,
# and the package with its test extras.
# Safe to run again: it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

need_egl=0
for lib in libEGL.so.1 libEGL_mesa.so.0 libgbm.so.1 libOpenGL.so.0; do
  ldconfig -p 2>/dev/null | grep -q "$lib" || need_egl=1
done
[ -e /usr/lib/x86_64-linux-gnu/dri/swrast_dri.so ] || ls /usr/lib/*/dri/*swrast* >/dev/null 2>&1 || need_egl=1
debs=""
[ "$need_egl" = 1 ] && debs="libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libopengl0"
# Debian's chromium: the browser tests of `fauna-usd edit` (playwright cannot download one here).
[ -x /usr/bin/chromium ] || [ -x /usr/lib/chromium/chromium ] || debs="$debs chromium"
if [ -n "$debs" ]; then
  if [ "$(id -u)" = 0 ]; then
    echo "setup: installing Debian packages:$debs"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    # shellcheck disable=SC2086
    apt-get install -y -qq $debs >/dev/null
  else
    echo "setup: Debian packages missing; run as root or: sudo apt-get install$debs" >&2
  fi
fi

if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$PY" -m venv .venv
fi
stamp=.venv/.fauna_usd-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  echo "setup: installing fauna_usd and its dependencies into .venv"
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
  .venv/bin/python -m pip install -q -e ".[test]"
  touch "$stamp"
fi
echo "setup: ready (.venv/bin/fauna-usd)"
