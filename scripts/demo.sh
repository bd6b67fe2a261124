#!/usr/bin/env bash
# Set up, then generate a small dataset, train, synthesize a new body shape and a new motion.
# Writes ./demo-out/{model,dataset,report.json,*.glb}. The first run builds Anny's cache first (minutes).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/clothlayer demo --out "${1:-demo-out}"
