"""The service's one configuration object, read from ``CLOTHLAYER_*`` environment variables.

The defaults describe the embedded single-machine mode (SQLite, the local store, kombu's
SQLAlchemy transport on SQLite); production swaps in PostgreSQL and Redis by setting
``CLOTHLAYER_DATABASE_URL`` and ``CLOTHLAYER_BROKER_URL`` alone. Validators refuse unsafe
values outside development.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from models_store.cache import DEFAULT_MAX_BYTES, DEFAULT_MIN_IDLE_SECONDS, DEFAULT_STORE_MAX_BYTES

_DEFAULT_DATA_DIR = Path("var")


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="CLOTHLAYER_", extra="ignore")

    environment: Literal["development", "test", "production"] = "development"

    #: Everything the service writes (uploads, canonical arrays, results) lives under here.
    data_dir: Path = _DEFAULT_DATA_DIR
    #: Versioned model store root; on a shared filesystem when workers run on several machines.
    #: With ``s3_bucket`` set it holds only a local cache of the versions read (and staging).
    store_dir: Path | None = None
    database_url: str | None = None
    broker_url: str | None = None

    # --- the model store on S3-compatible object storage --------------------------------------
    #: Set, the model store lives in this bucket (models_store.s3); unset, in ``store_dir``.
    s3_bucket: str | None = None
    #: Key prefix inside the bucket, so that several deployments can share one bucket.
    s3_prefix: str = ""
    #: The S3 endpoint (MinIO, Ceph, ...: ``http://minio:9000``); unset, AWS's for the region.
    s3_endpoint_url: str | None = None
    s3_region: str | None = None
    #: Credentials; unset, boto3's usual chain (``AWS_*`` variables, profile, instance role).
    s3_access_key_id: str | None = Field(default=None, repr=False)
    s3_secret_access_key: str | None = Field(default=None, repr=False)
    #: On S3, each host keeps local copies of what it read: at most this many bytes of files
    #: (uploads, arrays, results) in ``data_dir/cache`` and of model versions in ``store_dir``,
    #: the least recently used deleted first (models_store.cache) ...
    s3_cache_max_bytes: int = Field(default=DEFAULT_MAX_BYTES, ge=0)
    s3_store_cache_max_bytes: int = Field(default=DEFAULT_STORE_MAX_BYTES, ge=0)
    #: ... but never a copy used within this many seconds (so the caches may exceed their bound
    #: while that much is in use).
    s3_cache_min_idle_seconds: float = Field(default=DEFAULT_MIN_IDLE_SECONDS, ge=0)

    # --- uploads (tus) ---------------------------------------------------------------------
    #: Largest accepted upload, bytes (announced as Tus-Max-Size).
    max_upload_bytes: int = 8 * 1024**3
    #: An upload not touched for this long is expired and its bytes deleted.
    upload_expiry_seconds: int = 24 * 3600
    #: Largest uncompressed archive we agree to look into, and the ratio beyond which a member is
    #: treated as a zip bomb (checked by the core's readers; passed on where they take limits).
    max_uncompressed_bytes: int = 32 * 1024**3

    # --- jobs ------------------------------------------------------------------------------
    #: A running job whose worker has not renewed its lease for this long is presumed dead.
    job_lease_seconds: float = 60.0
    #: How often a running task renews its lease.
    job_heartbeat_seconds: float = 10.0
    #: A queued job whose message has not been picked up for this long is re-sent.
    job_requeue_after_seconds: float = 120.0
    #: How often the reaper looks for lost and dead jobs.
    reaper_interval_seconds: float = 30.0
    #: Redis transport: an unacknowledged message is redelivered after this many seconds.
    broker_visibility_timeout: int = 3600
    #: Prefix of every broker key (Redis), so that several deployments can share one server.
    broker_key_prefix: str = ""
    #: A job is attempted at most this many times (the claim counts attempts).
    job_max_attempts: int = 5

    # --- synthesis ---------------------------------------------------------------------------
    #: Requests with at most this many frames are answered synchronously (the API waits for the
    #: worker up to ``sync_wait_seconds``); longer ones return a job at once.
    sync_max_frames: int = 300
    sync_wait_seconds: float = 30.0

    # --- science core --------------------------------------------------------------------------
    anny_cache_dir: Path | None = None
    warp_cache_path: Path | None = None

    # --- security ------------------------------------------------------------------------------
    #: Pepper mixed into API-key hashes. Must be set (and secret) in production.
    secret_key: str = Field(default="development-only-secret", repr=False)

    #: Bearer token Prometheus presents to scrape ``/metrics`` (``authorization:
    #: credentials_file`` in its scrape config); unset, only admin API keys may read it.
    metrics_token: str | None = Field(default=None, repr=False)

    log_level: str = "INFO"
    log_json: bool = True

    @field_validator("s3_bucket", "s3_endpoint_url", "s3_region", "s3_access_key_id",
                     "s3_secret_access_key", mode="before")
    @classmethod
    def _empty_is_unset(cls, value: object) -> object:
        # compose passes ${CLOTHLAYER_S3_BUCKET:-} through as "" when it is not set
        return None if value == "" else value

    @model_validator(mode="after")
    def _refuse_unsafe_production(self) -> Settings:
        if self.environment == "production":
            if not self.secret_key or self.secret_key == "development-only-secret":
                raise ValueError("CLOTHLAYER_SECRET_KEY must be set to a secret in production")
            if self.database_url is None or self.database_url.startswith("sqlite"):
                raise ValueError("production needs CLOTHLAYER_DATABASE_URL on a server database")
            if self.broker_url is None:
                raise ValueError("production needs CLOTHLAYER_BROKER_URL")
        if (self.s3_access_key_id is None) != (self.s3_secret_access_key is None):
            raise ValueError("set CLOTHLAYER_S3_ACCESS_KEY_ID and CLOTHLAYER_S3_SECRET_ACCESS_KEY"
                             " together (or neither, for boto3's own credential chain)")
        if self.s3_bucket is None and self.s3_endpoint_url is not None:
            raise ValueError("CLOTHLAYER_S3_ENDPOINT_URL is set but CLOTHLAYER_S3_BUCKET is not")
        if self.job_heartbeat_seconds >= self.job_lease_seconds:
            raise ValueError("job_heartbeat_seconds must be shorter than job_lease_seconds")
        return self

    # Derived locations -------------------------------------------------------------------------
    @property
    def resolved_database_url(self) -> str:
        return self.database_url or f"sqlite:///{(self.data_dir / 'clothlayer.sqlite').resolve()}"

    @property
    def resolved_broker_url(self) -> str:
        return self.broker_url or f"sqla+sqlite:///{(self.data_dir / 'broker.sqlite').resolve()}"

    @property
    def resolved_store_dir(self) -> Path:
        return self.store_dir or self.data_dir / "models"

    @property
    def uploads_dir(self) -> Path:
        return self.data_dir / "uploads"

    @property
    def sequences_dir(self) -> Path:
        return self.data_dir / "sequences"

    @property
    def results_dir(self) -> Path:
        return self.data_dir / "results"


@lru_cache
def get_settings() -> Settings:
    """The process's settings (read once from the environment)."""
    return Settings()
