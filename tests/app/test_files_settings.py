"""Settings pick the file storage: the folder by default (and for empty S3 values, which is
what compose passes when the s3 profile is not used), S3 when a bucket is set; the compose
file's s3 profile brings MinIO and the bucket."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from app.files import files_for
from app.runtime import Runtime
from app.settings import Settings
from models_store.files import LocalFiles

ROOT = Path(__file__).resolve().parents[2]


def test_empty_s3_settings_mean_the_folder(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path, s3_bucket="", s3_endpoint_url="", s3_access_key_id="",
                 s3_secret_access_key="")
    assert s.s3_bucket is None and s.s3_endpoint_url is None
    files = files_for(s)
    assert isinstance(files, LocalFiles) and files.root == tmp_path


def test_s3_settings_mean_the_bucket(tmp_path: Path) -> None:
    from models_store.s3files import S3Files

    s = Settings(data_dir=tmp_path, s3_bucket="b", s3_prefix="p",
                 s3_endpoint_url="http://127.0.0.1:1", s3_region="us-east-1",
                 s3_access_key_id="k", s3_secret_access_key="s", s3_cache_max_bytes=1000,
                 s3_store_cache_max_bytes=2000, s3_cache_min_idle_seconds=30)
    files = files_for(s)
    assert isinstance(files, S3Files)
    assert (files.bucket, files.prefix, files.cache_dir) == ("b", "p", tmp_path / "cache")
    assert files_for(s) is files  # one client per configuration and process
    # the caches' bounds (models_store.cache), of the files and of the store's versions
    assert (files.cache.max_bytes, files.cache.min_idle_seconds) == (1000, 30)
    store = Runtime(s).store.storage
    assert (store.cache.max_bytes, store.cache.min_idle_seconds) == (2000, 30)  # type: ignore[attr-defined]
    assert Settings().s3_cache_max_bytes == 10 * 1024**3


def test_cache_bounds_must_not_be_negative() -> None:
    with pytest.raises(ValidationError, match="s3_cache_max_bytes"):
        Settings(s3_cache_max_bytes=-1)


def test_compose_s3_profile() -> None:
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert services["minio"]["profiles"] == ["s3"] and "healthcheck" in services["minio"]
    assert "mc mb" in " ".join(services["minio-bucket"]["command"])
    assert services["api"]["depends_on"]["minio-bucket"]["required"] is False
    for name in ("api", "worker"):
        assert "CLOTHLAYER_S3_BUCKET" in services[name]["environment"]
