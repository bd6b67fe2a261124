"""The model store on S3-compatible object storage (AWS S3, MinIO, Ceph, moto's server).

Bucket layout, under an optional ``prefix``::

    <studio>/<model>/objects/<key>-<token>/<file>   a publication's files, written first
    <studio>/<model>/versions/<n>/version.json      the manifest, written last: the version
    <studio>/<model>/aliases/<alias>                JSON naming a version, one PUT per move

Files go under a name unique to the publication, not under the version number, so two
publishers racing for one number never overwrite each other's files; the number is taken by
writing the manifest with ``If-None-Match: *`` (S3 refuses it with 412 when the key exists), and
the loser tries the next number without uploading again. A version without its manifest does not
exist: listing looks at manifest keys only, and a publisher killed before the manifest leaves
only an ``objects/`` tree that :meth:`S3Storage.clean_staging` removes. An object store that
ignores ``If-None-Match`` would let two publishers take one number; :meth:`check_writable`
refuses such a store.

Readers get local folders: a version is downloaded once into ``cache_dir`` (every file checked
against the manifest's sha256, :class:`IntegrityError` otherwise) and renamed into place whole;
beyond ``cache_max_bytes`` the least recently used versions are deleted (``models_store.cache``).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import boto3
from botocore.config import Config
from botocore.exceptions import ClientError

from models_store.cache import DEFAULT_MIN_IDLE_SECONDS, DEFAULT_STORE_MAX_BYTES, LocalCache
from models_store.storage import (
    VERSION_FILE,
    IntegrityError,
    Storage,
    StoreError,
    clean_local_staging,
    sha256_file,
)

_MISSING = {"NoSuchKey", "404", "NotFound"}
#: Top-level folders of the service's files (models_store.s3files) beside the studios' models:
#: the store's sweep leaves them alone (studio names are the service's hex ids).
FILE_AREAS = frozenset({"uploads", "sequences", "results"})
_CONFLICT = {"PreconditionFailed", "412", "ConditionalRequestConflict", "409"}
#: Manifests a process keeps in memory (a few kB each), the least recently read dropped first.
MANIFESTS_KEPT = 4096


def _code(exc: ClientError) -> str:
    return str(exc.response.get("Error", {}).get("Code", ""))


def make_client(*, endpoint_url: str | None = None, region: str | None = None,
                access_key_id: str | None = None, secret_access_key: str | None = None) -> Any:
    """A boto3 S3 client (thread-safe; path-style addressing on a custom endpoint)."""
    return boto3.session.Session().client(
        "s3", endpoint_url=endpoint_url, region_name=region,
        aws_access_key_id=access_key_id, aws_secret_access_key=secret_access_key,
        config=Config(retries={"max_attempts": 5, "mode": "standard"},
                      s3={"addressing_style": "path"} if endpoint_url else None),
    )


class S3Storage(Storage):
    """Versions and aliases in ``bucket`` under ``prefix``; ``cache_dir`` holds local copies."""

    def __init__(self, client: Any, bucket: str, *, prefix: str = "",
                 cache_dir: Path | str, sweep_interval_seconds: float = 3600.0,
                 cache_max_bytes: int = DEFAULT_STORE_MAX_BYTES,
                 cache_min_idle_seconds: float = DEFAULT_MIN_IDLE_SECONDS) -> None:
        self.client = client
        self.bucket = bucket
        self.prefix = prefix.strip("/")
        self.root = Path(cache_dir)
        self.staging_root = self.root / ".staging"
        #: bounds the cached versions (models_store.cache: least recently used evicted first)
        self.cache = LocalCache(self.root, max_bytes=cache_max_bytes,
                                min_idle_seconds=cache_min_idle_seconds, marker=VERSION_FILE)
        self._conditional_checked = False
        #: A sweep of the whole bucket (``clean_staging`` without a key, which the reaper calls
        #: every few seconds) lists every object: done at most this often per process.
        self.sweep_interval_seconds = sweep_interval_seconds
        self._last_sweep: float | None = None
        #: Manifests read, by key: finding a job's version (find_by_key, on every training)
        #: reads every manifest of the model, one GET each, and they never change.
        self._manifests: OrderedDict[str, bytes] = OrderedDict()
        self._manifests_lock = threading.Lock()

    @classmethod
    def connect(cls, bucket: str, *, cache_dir: Path | str, prefix: str = "",
                endpoint_url: str | None = None, region: str | None = None,
                access_key_id: str | None = None,
                secret_access_key: str | None = None,
                cache_max_bytes: int = DEFAULT_STORE_MAX_BYTES,
                cache_min_idle_seconds: float = DEFAULT_MIN_IDLE_SECONDS) -> S3Storage:
        """A store on ``bucket`` at ``endpoint_url`` (AWS when None). Credentials left None
        come from boto3's usual chain (``AWS_*`` variables, profile, instance role)."""
        client = make_client(endpoint_url=endpoint_url, region=region,
                             access_key_id=access_key_id, secret_access_key=secret_access_key)
        return cls(client, bucket, prefix=prefix, cache_dir=cache_dir,
                   cache_max_bytes=cache_max_bytes, cache_min_idle_seconds=cache_min_idle_seconds)

    def _key(self, key: str) -> str:
        return f"{self.prefix}/{key}" if self.prefix else key

    def _unkey(self, key: str) -> str:
        return key[len(self.prefix) + 1:] if self.prefix else key

    def _keys(self, prefix: str) -> Iterator[dict[str, Any]]:
        """Every object under the folder ``prefix`` (key relative to the store, with dates)."""
        folder = self._key(prefix.strip("/")) if prefix else self.prefix
        pages = self.client.get_paginator("list_objects_v2").paginate(
            Bucket=self.bucket, Prefix=f"{folder}/" if folder else "")
        for page in pages:
            for obj in page.get("Contents", []):
                yield {**obj, "Key": self._unkey(obj["Key"])}

    def _studios(self) -> list[str]:
        """The top-level folders of the store (studios), not the service's file areas."""
        names = []
        pages = self.client.get_paginator("list_objects_v2").paginate(
            Bucket=self.bucket, Prefix=f"{self.prefix}/" if self.prefix else "", Delimiter="/")
        for page in pages:
            for common in page.get("CommonPrefixes", []):
                name = common["Prefix"].rstrip("/").rsplit("/", 1)[-1]
                if name not in FILE_AREAS:
                    names.append(name)
        return names

    # --- small objects ----------------------------------------------------------------------
    def read(self, key: str) -> bytes:
        manifest = key.endswith(f"/{VERSION_FILE}")
        if manifest:
            with self._manifests_lock:
                cached = self._manifests.get(key)
                if cached is not None:
                    self._manifests.move_to_end(key)
                    return cached
        try:
            body: bytes = self.client.get_object(Bucket=self.bucket, Key=self._key(key))[
                "Body"].read()
        except ClientError as exc:
            if _code(exc) in _MISSING:
                raise FileNotFoundError(key) from None
            raise
        if manifest:  # written once with If-None-Match, never changed: read once per process
            with self._manifests_lock:
                self._manifests[key] = body
                while len(self._manifests) > MANIFESTS_KEPT:
                    self._manifests.popitem(last=False)
        return body

    def replace(self, key: str, data: bytes) -> None:
        # one PUT is atomic in S3: a GET sees the old object or the new one, never a mix
        self.client.put_object(Bucket=self.bucket, Key=self._key(key), Body=data)

    def delete(self, key: str) -> None:
        self.read(key)  # DELETE on a missing key succeeds in S3: say it was absent
        self.client.delete_object(Bucket=self.bucket, Key=self._key(key))

    def list(self, prefix: str) -> list[str]:
        names: set[str] = set()
        pages = self.client.get_paginator("list_objects_v2").paginate(
            Bucket=self.bucket, Prefix=self._key(prefix.rstrip("/") + "/"), Delimiter="/")
        for page in pages:
            for common in page.get("CommonPrefixes", []):
                names.add(common["Prefix"].rstrip("/").rsplit("/", 1)[-1])
            for obj in page.get("Contents", []):
                names.add(obj["Key"].rsplit("/", 1)[-1])
        return sorted(names)

    # --- versions --------------------------------------------------------------------------------
    def upload(self, staged: Path, model_key: str) -> dict[str, Any]:
        # the staging folder's name is "<key>-<random>": unique to this publication
        objects = f"objects/{staged.name}-{uuid.uuid4().hex[:8]}"
        for path in sorted(staged.rglob("*")):
            if path.is_file() and path.name != VERSION_FILE:
                rel = path.relative_to(staged).as_posix()
                self.client.upload_file(str(path), self.bucket,
                                        self._key(f"{model_key}/{objects}/{rel}"))
        return {"objects": objects}

    def create_version(self, version_key: str, staged: Path, manifest: bytes) -> bool:
        try:
            self.client.put_object(Bucket=self.bucket, Key=self._key(
                f"{version_key}/{VERSION_FILE}"), Body=manifest, IfNoneMatch="*",
                ContentType="application/json")
        except ClientError as exc:
            if _code(exc) in _CONFLICT:  # another publisher took this number
                return False
            raise
        with self._manifests_lock:
            self._manifests[f"{version_key}/{VERSION_FILE}"] = manifest
        # the staged files are the version's: they become its cached copy, not fetched again
        (staged / VERSION_FILE).write_bytes(manifest)
        target = self.root / version_key
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.rename(staged, target)
        except OSError:  # already cached by a reader: the staging folder is removed as usual
            pass
        else:
            self.cache.added(target)
        return True

    def local_path(self, version_key: str, manifest: dict[str, Any]) -> Path:
        target = self.root / version_key
        # marked used first: an eviction then keeps it, or it is gone and fetched again below
        if self.cache.use(target) and self._cached(target) == manifest:
            return target  # published versions never change: the copy made earlier stands
        self.staging_root.mkdir(parents=True, exist_ok=True)
        if target.exists():  # a copy of another version under this number (a bucket emptied
            # and refilled, or another prefix on the same cache folder): set aside, fetch anew
            stale = Path(tempfile.mkdtemp(prefix="stale-", dir=self.staging_root))
            with contextlib.suppress(FileNotFoundError):
                os.rename(target, stale / "v")
            shutil.rmtree(stale, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(prefix="fetch-", dir=self.staging_root))
        try:
            model_key = version_key.rsplit("/versions/", 1)[0]
            objects = manifest.get("objects")
            if not isinstance(objects, str):
                raise IntegrityError(f"{version_key}: the manifest names no objects")
            for rel, expected in manifest.get("files", {}).items():
                dest = tmp / rel
                dest.parent.mkdir(parents=True, exist_ok=True)
                try:
                    self.client.download_file(self.bucket,
                                              self._key(f"{model_key}/{objects}/{rel}"),
                                              str(dest))
                except ClientError as exc:
                    if _code(exc) in _MISSING:
                        raise IntegrityError(
                            f"version {manifest.get('number')}: file {rel!r} is missing"
                        ) from None
                    raise
                actual = sha256_file(dest)
                if actual != expected:
                    raise IntegrityError(
                        f"version {manifest.get('number')}: file {rel!r} has sha256 {actual}, "
                        f"recorded {expected}"
                    )
            (tmp / VERSION_FILE).write_text(json.dumps(manifest, indent=2, sort_keys=True))
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.rename(tmp, target)
            except OSError:  # another reader put the same version in place first
                if self._cached(target) != manifest:
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        self.cache.added(target)
        return target

    @staticmethod
    def _cached(target: Path) -> dict[str, Any] | None:
        try:
            cached: dict[str, Any] = json.loads((target / VERSION_FILE).read_text())
        except (FileNotFoundError, ValueError):
            return None
        return cached

    def clean_staging(self, *, older_than_seconds: float, key: str | None) -> int:
        """Local staging folders, and ``objects/`` trees that no manifest names (those of a
        publisher killed before its manifest), untouched for ``older_than_seconds``; the
        bucket-wide sweep (no ``key``) at most once per ``sweep_interval_seconds``."""
        removed = clean_local_staging(self.staging_root, older_than_seconds=older_than_seconds,
                                      key=key)
        if key is None:
            now_m = time.monotonic()
            if (self._last_sweep is not None
                    and now_m - self._last_sweep < self.sweep_interval_seconds):
                return removed
            self._last_sweep = now_m
        trees: dict[str, list[dict[str, Any]]] = {}
        manifests: list[tuple[list[str], str]] = []
        for obj in (o for top in self._studios() for o in self._keys(top)):
            parts = obj["Key"].split("/")
            if len(parts) >= 5 and parts[2] == "objects":
                tree = "/".join(parts[:4])
                if key is None or parts[3].startswith(f"{key}-"):
                    trees.setdefault(tree, []).append(obj)
            elif len(parts) == 5 and parts[2] == "versions" and parts[4] == VERSION_FILE:
                manifests.append((parts, obj["Key"]))
        named: set[str] = set()
        for parts, manifest_key in manifests if trees else []:  # nothing to keep without trees
            manifest = json.loads(self.read(manifest_key))
            named.add(f"{parts[0]}/{parts[1]}/{manifest.get('objects')}")
        now = datetime.now(UTC).timestamp()
        for tree, objs in trees.items():
            if tree in named:
                continue
            if now - max(o["LastModified"].timestamp() for o in objs) < older_than_seconds:
                continue
            for o in objs:
                self.client.delete_object(Bucket=self.bucket, Key=self._key(o["Key"]))
            removed += 1
        return removed

    def check_writable(self) -> None:
        """The bucket takes writes, and refuses a second conditional create of one key (the
        guarantee version numbering stands on), checked once per process."""
        self.root.mkdir(parents=True, exist_ok=True)
        probe = self._key(f".ready/{uuid.uuid4().hex}")
        self.client.put_object(Bucket=self.bucket, Key=probe, Body=b"", IfNoneMatch="*")
        try:
            if not self._conditional_checked:
                try:
                    self.client.put_object(Bucket=self.bucket, Key=probe, Body=b"",
                                           IfNoneMatch="*")
                except ClientError as exc:
                    if _code(exc) not in _CONFLICT:
                        raise
                else:
                    raise StoreError(
                        f"bucket {self.bucket!r} accepted a second If-None-Match write of one "
                        "key: two publishers could take the same version number"
                    )
                self._conditional_checked = True
        finally:
            self.client.delete_object(Bucket=self.bucket, Key=probe)

