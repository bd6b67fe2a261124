"""What a process needs to serve: settings, database, queue and store, built once from settings.

The API keeps one on ``app.state.runtime``; a worker process builds its own on first use.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.db import make_engine, make_read_session_factory, make_session_factory
from app.queue import CeleryJobQueue, JobQueue
from app.settings import Settings, get_settings
from models_store import ModelStore


@dataclass
class Runtime:
    settings: Settings

    @cached_property
    def engine(self) -> Engine:
        return make_engine(self.settings.resolved_database_url)

    @cached_property
    def session_factory(self) -> sessionmaker[Session]:
        return make_session_factory(self.engine)

    @cached_property
    def read_session_factory(self) -> sessionmaker[Session]:
        return make_read_session_factory(self.engine)

    @cached_property
    def queue(self) -> JobQueue:
        return CeleryJobQueue(self.settings)

    @cached_property
    def store(self) -> ModelStore:
        """On S3 when ``s3_bucket`` is set (``store_dir`` then caches versions), else the folder."""
        s = self.settings
        if s.s3_bucket is None:
            return ModelStore(s.resolved_store_dir)
        from models_store.s3 import S3Storage  # boto3 loads only where S3 is used

        return ModelStore(S3Storage.connect(
            s.s3_bucket, cache_dir=s.resolved_store_dir, prefix=s.s3_prefix,
            endpoint_url=s.s3_endpoint_url, region=s.s3_region,
            access_key_id=s.s3_access_key_id, secret_access_key=s.s3_secret_access_key,
            cache_max_bytes=s.s3_store_cache_max_bytes,
            cache_min_idle_seconds=s.s3_cache_min_idle_seconds,
        ))

    def ensure_dirs(self) -> None:
        s = self.settings
        for d in (s.data_dir, s.uploads_dir, s.sequences_dir, s.results_dir, s.resolved_store_dir):
            d.mkdir(parents=True, exist_ok=True)


_runtime: Runtime | None = None


def get_runtime() -> Runtime:
    global _runtime
    if _runtime is None:
        _runtime = Runtime(get_settings())
        _runtime.ensure_dirs()
    return _runtime
