#!/usr/bin/env bash
# Install the dashboard's pinned browser libraries (three.js) from the npm registry and copy them
# into app/dashboard/static/vendor/ (not committed). The app serves them itself: nothing is
# fetched from a CDN at run time. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/../frontend"
if ! command -v npm >/dev/null 2>&1; then
  echo "setup_dashboard: npm is needed (Node 20+)" >&2
  exit 1
fi
npm ci --no-audit --no-fund --loglevel=error
node vendor.mjs
