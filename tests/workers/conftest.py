"""Worker tests reuse the service environment of tests/app (real DB, broker, worker process)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "app"))
