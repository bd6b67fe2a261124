#!/usr/bin/env bash
# Set up, then run the whole service on this machine: SQLite, the local model store and a
# Celery worker on a broker that needs no server. Prints the URL and an admin key.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/clothlayer serve "$@"
