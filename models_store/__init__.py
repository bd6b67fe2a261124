"""The versioned model store: immutable numbered versions and movable aliases.

The rules live in :class:`ModelStore`; the bytes on a :class:`Storage` backend: a local folder
(:class:`LocalStorage`, the default) or S3-compatible object storage
(:class:`models_store.s3.S3Storage`, imported on its own so that boto3 loads only when used).

Layout of the local folder (one tree per studio and model name)::

    <root>/.staging/<key>-<random>/          a version being written (never read by anyone)
    <root>/<studio>/<model>/versions/<n>/    a published version: the core's files + version.json
    <root>/<studio>/<model>/aliases/<alias>  a small JSON file naming a version number

A version is written completely into a staging folder on the same filesystem and published with
one ``rename``, so readers see either no version or a whole one; a worker killed while writing
leaves only a staging folder, which :meth:`ModelStore.clean_staging` removes. Publishing is
idempotent on a caller's key (the training job id): publishing the same key twice returns the
first version. Aliases are replaced atomically with ``os.replace``. The S3 layout and its
guarantees are described in ``models_store/s3.py``.
"""

from models_store.storage import LocalStorage, Storage
from models_store.store import (
    AliasNotFound,
    IntegrityError,
    ModelStore,
    StoreError,
    VersionInfo,
    VersionNotFound,
    sha256_file,
)

__all__ = [
    "AliasNotFound",
    "IntegrityError",
    "LocalStorage",
    "ModelStore",
    "Storage",
    "StoreError",
    "VersionInfo",
    "VersionNotFound",
    "sha256_file",
]
