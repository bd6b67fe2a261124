"""Where a :class:`~models_store.ModelStore` keeps its bytes: the interface and the local folder.

The store's rules (names, numbering, manifests, idempotence on a key, aliases) live in
``store.py``; a backend only knows how to keep small objects (manifests, aliases), how to make a
staged version visible in one step, and how to hand a published version back as a local folder.
Keys are ``/``-separated and relative to the store's root, e.g. ``studio/skirt/versions/3``.

Two backends: :class:`LocalStorage` (a folder, possibly on a shared filesystem: today's layout
and behaviour) and :class:`models_store.s3.S3Storage` (S3-compatible object storage).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import tempfile
import time
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

#: The manifest's name inside a version; its presence is what makes a version exist.
VERSION_FILE = "version.json"
_CHUNK = 1024 * 1024


class StoreError(Exception):
    """Base class of the store's errors."""


class VersionNotFound(StoreError):
    pass


class AliasNotFound(StoreError):
    pass


class IntegrityError(StoreError):
    """A stored file is missing or its sha256 differs from the one recorded at publication."""


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(root: Path) -> None:
    for dirpath, _dirs, files in os.walk(root):
        for name in files:
            with open(os.path.join(dirpath, name), "rb") as f:
                os.fsync(f.fileno())
        _fsync_dir(Path(dirpath))


def clean_local_staging(staging_root: Path, *, older_than_seconds: float,
                        key: str | None) -> int:
    """Remove staging folders under ``staging_root`` (of ``key`` only, if given); how many."""
    if not staging_root.is_dir():
        return 0
    now = time.time()
    removed = 0
    for p in staging_root.iterdir():
        if key is not None and not p.name.startswith(f"{key}-"):
            continue
        try:
            age = now - p.stat().st_mtime
        except FileNotFoundError:
            continue
        if age >= older_than_seconds:
            shutil.rmtree(p, ignore_errors=True)
            removed += 1
    return removed


class Storage(ABC):
    """What the store needs from where it keeps versions and aliases.

    ``root`` is a local folder in every backend: the store itself for :class:`LocalStorage`, a
    cache of materialized versions for object storage. ``staging_root`` (under it, on the same
    filesystem) holds versions being written.
    """

    root: Path
    staging_root: Path

    # --- small objects: manifests and aliases ---------------------------------------------
    @abstractmethod
    def read(self, key: str) -> bytes:
        """The object's bytes; :class:`FileNotFoundError` if absent."""

    @abstractmethod
    def replace(self, key: str, data: bytes) -> None:
        """Write the object in one step: readers see the old bytes or the new, never a mix."""

    @abstractmethod
    def delete(self, key: str) -> None:
        """Remove the object; :class:`FileNotFoundError` if absent."""

    @abstractmethod
    def list(self, prefix: str) -> list[str]:
        """Names (not keys) of what lies directly under the folder ``prefix``, sorted."""

    # --- versions ------------------------------------------------------------------------------
    @abstractmethod
    def upload(self, staged: Path, model_key: str) -> dict[str, Any]:
        """Put the staged files where a version can refer to them, before it is numbered.

        Called once per publication; returns the fields the manifest must carry to find them
        (none when the files travel with the version, as in a folder).
        """

    @abstractmethod
    def create_version(self, version_key: str, staged: Path, manifest: bytes) -> bool:
        """Make the version at ``version_key`` exist with ``manifest``, unless it already does.

        Atomic: readers see no version or a whole one. False (and nothing changed) when
        another publisher took this number first.
        """

    @abstractmethod
    def local_path(self, version_key: str, manifest: dict[str, Any]) -> Path:
        """A local folder holding the published version's files and its manifest."""

    @abstractmethod
    def clean_staging(self, *, older_than_seconds: float, key: str | None) -> int:
        """Remove what abandoned publications left (of ``key`` only, if given); how many."""

    @abstractmethod
    def check_writable(self) -> None:
        """Raise if the store cannot be written (for readiness checks)."""


class LocalStorage(Storage):
    """A folder: versions are published by renaming a staging folder (see the package doc)."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.staging_root = self.root / ".staging"

    def read(self, key: str) -> bytes:
        return (self.root / key).read_bytes()

    def replace(self, key: str, data: bytes) -> None:
        path = self.root / key
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        _fsync_dir(path.parent)

    def delete(self, key: str) -> None:
        (self.root / key).unlink()

    def list(self, prefix: str) -> list[str]:
        folder = self.root / prefix
        if not folder.is_dir():
            return []
        return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))

    def upload(self, staged: Path, model_key: str) -> dict[str, Any]:
        return {}  # the staged folder itself becomes the version

    def create_version(self, version_key: str, staged: Path, manifest: bytes) -> bool:
        (staged / VERSION_FILE).write_bytes(manifest)
        _fsync_tree(staged)
        target = self.root / version_key
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.rename(staged, target)
        except OSError as exc:  # somebody published this number first
            if exc.errno in (errno.EEXIST, errno.ENOTEMPTY):
                return False
            raise
        _fsync_dir(target.parent)
        return True

    def local_path(self, version_key: str, manifest: dict[str, Any]) -> Path:
        return self.root / version_key

    def clean_staging(self, *, older_than_seconds: float, key: str | None) -> int:
        return clean_local_staging(self.staging_root, older_than_seconds=older_than_seconds,
                                   key=key)

    def check_writable(self) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".ready-", dir=self.root)
        os.close(fd)
        os.unlink(tmp)
