"""The service's file storage (uploads, canonical arrays, results), built once per settings.

On S3 when ``s3_bucket`` is set (``models_store.s3files``: the deployment's bucket and prefix,
local copies under ``data_dir/cache``, bounded by ``s3_cache_max_bytes``), else the folder
``data_dir`` as before (``models_store.files.LocalFiles``). Keys: ``uploads/...``,
``sequences/...``, ``results/...``.
"""

from __future__ import annotations

import threading

from app.settings import Settings
from models_store.files import Files, LocalFiles

_BUILT: dict[tuple[object, ...], Files] = {}
_LOCK = threading.Lock()


def files_for(settings: Settings) -> Files:
    """The file storage ``settings`` describe (one per distinct configuration and process)."""
    s = settings
    key = (str(s.data_dir.resolve()), s.s3_bucket, s.s3_prefix, s.s3_endpoint_url, s.s3_region,
           s.s3_access_key_id, s.s3_cache_max_bytes, s.s3_cache_min_idle_seconds)
    with _LOCK:
        built = _BUILT.get(key)
        if built is None:
            if s.s3_bucket is None:
                built = LocalFiles(s.data_dir)
            else:
                from models_store.s3files import S3Files  # boto3 loads only where S3 is used

                built = S3Files.connect(
                    s.s3_bucket, cache_dir=s.data_dir / "cache", prefix=s.s3_prefix,
                    endpoint_url=s.s3_endpoint_url, region=s.s3_region,
                    access_key_id=s.s3_access_key_id,
                    secret_access_key=s.s3_secret_access_key,
                    cache_max_bytes=s.s3_cache_max_bytes,
                    cache_min_idle_seconds=s.s3_cache_min_idle_seconds)
            _BUILT[key] = built
        return built
