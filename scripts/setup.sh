#!/usr/bin/env bash
# Create .venv (Python 3.11) and install clothlayer with its pinned dependencies.
# Safe to run again: it only installs what is missing or changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
# torch==2.13.0 is pinned in pyproject.toml: its CPU build is on these machines' local wheel
# index; a torch range would pull a multi-gigabyte CUDA build instead.
.venv/bin/python -m pip install --quiet -e ".[dev,sim]"
# The dashboard's viewer (three.js) comes from the npm registry at setup, never a CDN at run time.
bash scripts/setup_dashboard.sh
