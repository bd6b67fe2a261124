"""Fixtures for the service tests: see service_env.py (real databases, brokers, workers)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from service_env import ServiceEnv, service_env


@pytest.fixture(scope="module", params=["postgres", "sqlite"])
def env(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
        ) -> Iterator[ServiceEnv]:
    """The service on PostgreSQL + Redis and on the embedded SQLite mode (no worker); a module
    with ``FOLDER_ONLY = True`` (tests of the local folder's own behaviour) keeps it on the
    folder when the suite runs on S3 (``CLOTHLAYER_TEST_STORAGE=s3``)."""
    folder = {"s3_bucket": None} if getattr(request.module, "FOLDER_ONLY", False) else {}
    with service_env(request.param, tmp_path_factory.mktemp(request.param), **folder) as e:
        yield e


@pytest.fixture(scope="module")
def pg_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceEnv]:
    with service_env("postgres", tmp_path_factory.mktemp("pg")) as e:
        yield e
