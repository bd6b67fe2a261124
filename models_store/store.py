"""The versioned model store's rules, on any :class:`~models_store.storage.Storage` backend."""

from __future__ import annotations

import contextlib
import json
import re
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from models_store.storage import (
    VERSION_FILE,
    AliasNotFound,
    IntegrityError,
    LocalStorage,
    Storage,
    StoreError,
    VersionNotFound,
    sha256_file,
)

__all__ = [
    "VERSION_FILE",
    "AliasNotFound",
    "IntegrityError",
    "ModelStore",
    "StoreError",
    "VersionInfo",
    "VersionNotFound",
    "sha256_file",
]

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")


@dataclass(frozen=True)
class VersionInfo:
    """A published version: its number, a local folder with its files, and its manifest."""

    number: int
    path: Path
    manifest: dict[str, Any]


def _check_name(kind: str, name: str) -> str:
    if not _NAME_RE.match(name) or name in (".", ".."):
        raise StoreError(
            f"invalid {kind} {name!r}: use letters, digits, '.', '_' or '-' (at most 128)"
        )
    return name


class ModelStore:
    """Versions and aliases on ``storage`` (a folder given as a path, or any backend)."""

    def __init__(self, storage: Storage | Path | str) -> None:
        self.storage = storage if isinstance(storage, Storage) else LocalStorage(storage)
        self.root = self.storage.root
        self.staging_root = self.storage.staging_root

    # --- keys and local paths ---------------------------------------------------------------
    def _model_key(self, studio: str, model: str) -> str:
        return f"{_check_name('studio', studio)}/{_check_name('model name', model)}"

    def _version_key(self, studio: str, model: str, number: int) -> str:
        return f"{self._model_key(studio, model)}/versions/{int(number)}"

    def _alias_key(self, studio: str, model: str, alias: str) -> str:
        return f"{self._model_key(studio, model)}/aliases/{_check_name('alias', alias)}"

    def model_dir(self, studio: str, model: str) -> Path:
        """The model's local folder (the store itself, or its cache on object storage)."""
        return self.root / self._model_key(studio, model)

    def version_dir(self, studio: str, model: str, number: int) -> Path:
        """A local folder with the version's files (materialized first on object storage)."""
        return self.get(studio, model, number).path

    # --- writing a version ------------------------------------------------------------------
    @contextlib.contextmanager
    def staging(self, key: str) -> Iterator[Path]:
        """A fresh folder to write a version into; removed on error (and if never published)."""
        _check_name("key", key)
        self.staging_root.mkdir(parents=True, exist_ok=True)
        path = Path(tempfile.mkdtemp(prefix=f"{key}-", dir=self.staging_root))
        try:
            yield path
        finally:
            shutil.rmtree(path, ignore_errors=True)

    def find_by_key(self, studio: str, model: str, key: str) -> VersionInfo | None:
        """The version published under ``key``, if any (makes publication idempotent)."""
        for number in self.list_versions(studio, model):
            manifest = self.read_manifest(studio, model, number)
            if manifest.get("key") == key:
                return self._info(studio, model, number, manifest)
        return None

    def publish(
        self,
        studio: str,
        model: str,
        staged: Path,
        *,
        key: str,
        record: dict[str, Any],
    ) -> VersionInfo:
        """Publish the staged folder as the next version number, atomically.

        ``record`` (dataset hash, configuration, code version, metrics, who) is written into
        ``version.json`` with the number, key, time and the sha256 of every staged file. If a
        version with the same ``key`` already exists, it is returned and nothing is written.
        The files are stored first and the manifest last, so a version is never seen half
        written; a number another publisher took meanwhile is skipped.
        """
        existing = self.find_by_key(studio, model, key)
        if existing is not None:
            return existing
        if not staged.is_dir() or staged.parent.resolve() != self.staging_root.resolve():
            raise StoreError(f"{staged} is not a staging folder of this store")
        files = {
            p.relative_to(staged).as_posix(): sha256_file(p)
            for p in sorted(staged.rglob("*"))
            if p.is_file() and p.name != VERSION_FILE
        }
        located = self.storage.upload(staged, self._model_key(studio, model))
        for _ in range(1000):
            number = max(self.list_versions(studio, model), default=0) + 1
            manifest = {
                **record,
                **located,
                "model": model,
                "studio": studio,
                "number": number,
                "key": key,
                "published_at": datetime.now(UTC).isoformat(),
                "files": files,
            }
            body = json.dumps(manifest, indent=2, sort_keys=True).encode()
            if self.storage.create_version(self._version_key(studio, model, number), staged,
                                           body):
                return self._info(studio, model, number, manifest)
        raise StoreError("could not allocate a version number")

    # --- reading -------------------------------------------------------------------------------
    def _info(self, studio: str, model: str, number: int,
              manifest: dict[str, Any]) -> VersionInfo:
        path = self.storage.local_path(self._version_key(studio, model, number), manifest)
        return VersionInfo(number, path, manifest)

    def list_versions(self, studio: str, model: str) -> list[int]:
        """Published version numbers, ascending (a version without its manifest is absent)."""
        names = self.storage.list(f"{self._model_key(studio, model)}/versions")
        return sorted(int(n) for n in names if n.isdigit())

    def read_manifest(self, studio: str, model: str, number: int) -> dict[str, Any]:
        key = f"{self._version_key(studio, model, number)}/{VERSION_FILE}"
        try:
            data: dict[str, Any] = json.loads(self.storage.read(key))
        except FileNotFoundError:
            raise VersionNotFound(f"model {model!r} has no version {number}") from None
        return data

    def get(self, studio: str, model: str, number: int, *, verify: bool = False) -> VersionInfo:
        """A published version; its files are in ``.path`` (checksummed when fetched)."""
        info = self._info(studio, model, number, self.read_manifest(studio, model, number))
        if verify:
            self.verify(info)
        return info

    def verify(self, info: VersionInfo) -> None:
        """Recompute every file's sha256 against ``version.json``; raise :class:`IntegrityError`."""
        verify_folder(info.path, info.manifest, info.number)

    # --- aliases ---------------------------------------------------------------------------------
    def set_alias(self, studio: str, model: str, alias: str, number: int) -> None:
        """Point ``alias`` at version ``number`` (one atomic write: readers see old or new)."""
        key = self._alias_key(studio, model, alias)
        if alias.isdigit():
            raise StoreError("an alias cannot be a number (numbers name versions)")
        self.read_manifest(studio, model, number)  # raises VersionNotFound
        body = json.dumps({"version": int(number), "updated_at": datetime.now(UTC).isoformat()})
        self.storage.replace(key, body.encode())

    def delete_alias(self, studio: str, model: str, alias: str) -> None:
        try:
            self.storage.delete(self._alias_key(studio, model, alias))
        except FileNotFoundError:
            raise AliasNotFound(f"model {model!r} has no alias {alias!r}") from None

    def get_alias(self, studio: str, model: str, alias: str) -> int:
        try:
            return int(json.loads(self.storage.read(self._alias_key(studio, model, alias)))
                       ["version"])
        except FileNotFoundError:
            raise AliasNotFound(f"model {model!r} has no alias {alias!r}") from None

    def list_aliases(self, studio: str, model: str) -> dict[str, int]:
        out = {}
        for name in self.storage.list(f"{self._model_key(studio, model)}/aliases"):
            with contextlib.suppress(FileNotFoundError, ValueError, KeyError, StoreError):
                out[name] = self.get_alias(studio, model, name)
        return out

    def resolve(self, studio: str, model: str, ref: str) -> int:
        """A version number from ``"3"`` or an alias name."""
        if ref.isdigit():
            number = int(ref)
            self.read_manifest(studio, model, number)
            return number
        return self.get_alias(studio, model, ref)

    # --- housekeeping -----------------------------------------------------------------------------
    def clean_staging(self, *, older_than_seconds: float = 0.0, key: str | None = None) -> int:
        """Remove what abandoned publications left (of ``key`` only, if given); how many."""
        return self.storage.clean_staging(older_than_seconds=older_than_seconds, key=key)

    def check_writable(self) -> None:
        """Raise if the store cannot be written (for readiness checks)."""
        self.storage.check_writable()


def verify_folder(folder: Path, manifest: dict[str, Any], number: int) -> None:
    """Check every file the manifest lists against its sha256; raise :class:`IntegrityError`."""
    for rel, expected in manifest.get("files", {}).items():
        path = folder / rel
        if not path.is_file():
            raise IntegrityError(f"version {number}: file {rel!r} is missing")
        actual = sha256_file(path)
        if actual != expected:
            raise IntegrityError(
                f"version {number}: file {rel!r} has sha256 {actual}, recorded {expected}"
            )
