"""Suite-wide settings: persistent anny/warp caches and the reference-data location."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

_CACHE = Path(os.environ.get("CLOTHLAYER_CACHE_DIR", Path.home() / ".cache" / "clothlayer"))
os.environ.setdefault("ANNY_CACHE_DIR", str(_CACHE / "anny"))
os.environ.setdefault("WARP_CACHE_PATH", str(_CACHE / "warp"))

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CLOTHLAYER_SHARED_DIR", REPO.parent / "shared"))

#: The small Anny topology every fast test uses (1,229 vertices).
SMALL_TOPOLOGY = "notoes_collapse10pc"
#: The Anny bodies the suite loads (the service's workers load the small one too).
BODIES = (f"anny:{SMALL_TOPOLOGY}", "anny:anny", "anny:anny-full")


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist (``-n``, as scripts/test.sh runs), the controller has Anny's model
    cache built before its workers start: anny writes a cache file in place, so on a cold
    cache two workers (or a worker and a service's Celery worker) building the same body
    could read each other's half-written file. On a warm cache this only reads the files
    (about 5 s, in a child process so that the controller never imports torch)."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    code = ("from clothlayer.body import load_body_model\n"
            f"for name in {BODIES!r}:\n    load_body_model(name)\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO,
                   env={**os.environ, "PYTHONPATH": str(REPO)})


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` beside the repository; tests that need it skip with a reason if absent."""
    if not (SHARED / "data").is_dir():
        pytest.skip(f"reference data not found at {SHARED} (set CLOTHLAYER_SHARED_DIR)")
    return SHARED


@pytest.fixture(scope="session")
def small_body():  # type: ignore[no-untyped-def]
    """The real Anny body on its 1,229-vertex topology."""
    from clothlayer.body import load_body_model

    return load_body_model(f"anny:{SMALL_TOPOLOGY}")


@pytest.fixture(scope="session")
def s3_server():  # type: ignore[no-untyped-def]
    """moto's S3 server (a real HTTP endpoint) in its own process, with one bucket."""
    from tests.s3server import moto_server

    with moto_server() as server:
        yield server
