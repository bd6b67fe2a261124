#!/usr/bin/env bash
# Create .venv-blender with Blender as a Python module (PyPI `bpy`, pinned), for the test that
# plays our .glb and .usdc in Blender (tests/clothlayer/test_blender_playback.py). Blender is
# GPL: a test tool only, in its own interpreter, never imported by clothlayer/, app/ or
# workers/, and its own pins (numpy < 2) cannot touch .venv; the test runs a script in this
# interpreter as a subprocess. Safe to run again: it installs only when the pin is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
BPY_VERSION=5.0.1  # a bpy release has wheels for one Python minor: 5.0.x is for Python 3.11
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
if [ ! -x .venv-blender/bin/python ]; then
  "$PYTHON" -m venv .venv-blender
fi
if ! .venv-blender/bin/python -m pip show bpy 2>/dev/null | grep -qx "Version: $BPY_VERSION"; then
  .venv-blender/bin/python -m pip install --quiet --upgrade pip
  .venv-blender/bin/python -m pip install --quiet "bpy==$BPY_VERSION"
fi
# bpy links X11, GL and xkbcommon even without a display; .ci/run installs them on Debian
if ! .venv-blender/bin/python -c "import bpy" >/dev/null 2>&1; then
  echo "setup_blender: 'import bpy' fails; on Debian: apt-get install libx11-6 libxext6" \
       "libxrender1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6 libgl1" >&2
  .venv-blender/bin/python -c "import bpy" 2>&1 | tail -3 >&2 || true
fi
