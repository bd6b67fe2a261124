#!/usr/bin/env bash
# Set up, then run the linters, the type checker and the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# Blender (GPL, a test tool) in its own .venv-blender, for the test that plays our .glb and
# .usdc in it; here, not in setup.sh, which serve.sh and demo.sh run too
bash scripts/setup_blender.sh
export CLOTHLAYER_CACHE_DIR=${CLOTHLAYER_CACHE_DIR:-$HOME/.cache/clothlayer}
echo "== ruff" && .venv/bin/ruff check .
echo "== mypy" && .venv/bin/mypy
echo "== pytest"
set +e
# Two processes, one per core of the project's 2-core machines (CLOTHLAYER_TEST_WORKERS to
# change, 0 for one process); a file's tests stay on one process (--dist loadfile), so its
# module-scoped services and fixtures are set up once.
.venv/bin/pytest -q -ra -n "${CLOTHLAYER_TEST_WORKERS:-2}" --dist loadfile "$@"
status=$?
set -e
if [ "$status" -eq 5 ]; then
  echo "pytest collected no tests" >&2
fi
exit "$status"
