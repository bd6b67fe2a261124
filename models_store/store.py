"""Filesystem implementation of the versioned model store (see the package docstring)."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

VERSION_FILE = "version.json"
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")
_CHUNK = 1024 * 1024


class StoreError(Exception):
    """Base class of the store's errors."""


class VersionNotFound(StoreError):
    pass


class AliasNotFound(StoreError):
    pass


class IntegrityError(StoreError):
    """A stored file is missing or its sha256 differs from the one recorded at publication."""


@dataclass(frozen=True)
class VersionInfo:
    number: int
    path: Path
    manifest: dict[str, Any]


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def _check_name(kind: str, name: str) -> str:
    if not _NAME_RE.match(name) or name in (".", ".."):
        raise StoreError(
            f"invalid {kind} {name!r}: use letters, digits, '.', '_' or '-' (at most 128)"
        )
    return name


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


class ModelStore:
    """Versions and aliases under ``root`` (which must be one filesystem, possibly shared)."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.staging_root = self.root / ".staging"

    # --- paths ----------------------------------------------------------------------------
    def model_dir(self, studio: str, model: str) -> Path:
        return self.root / _check_name("studio", studio) / _check_name("model name", model)

    def version_dir(self, studio: str, model: str, number: int) -> Path:
        return self.model_dir(studio, model) / "versions" / str(int(number))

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
                return VersionInfo(number, self.version_dir(studio, model, number), manifest)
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
        """
        existing = self.find_by_key(studio, model, key)
        if existing is not None:
            return existing
        if not staged.is_dir() or staged.parent.resolve() != self.staging_root.resolve():
            raise StoreError(f"{staged} is not a staging folder of this store")
        files = {
            str(p.relative_to(staged)): sha256_file(p)
            for p in sorted(staged.rglob("*"))
            if p.is_file() and p.name != VERSION_FILE
        }
        versions_dir = self.model_dir(studio, model) / "versions"
        versions_dir.mkdir(parents=True, exist_ok=True)
        for _ in range(1000):
            number = max(self.list_versions(studio, model), default=0) + 1
            manifest = {
                **record,
                "model": model,
                "studio": studio,
                "number": number,
                "key": key,
                "published_at": datetime.now(UTC).isoformat(),
                "files": files,
            }
            (staged / VERSION_FILE).write_text(json.dumps(manifest, indent=2, sort_keys=True))
            _fsync_tree(staged)
            target = versions_dir / str(number)
            try:
                os.rename(staged, target)
            except OSError as exc:  # somebody published this number first: take the next one
                if exc.errno in (errno.EEXIST, errno.ENOTEMPTY):
                    continue
                raise
            _fsync_dir(versions_dir)
            return VersionInfo(number, target, manifest)
        raise StoreError("could not allocate a version number")

    # --- reading -------------------------------------------------------------------------------
    def list_versions(self, studio: str, model: str) -> list[int]:
        versions_dir = self.model_dir(studio, model) / "versions"
        if not versions_dir.is_dir():
            return []
        return sorted(int(p.name) for p in versions_dir.iterdir() if p.name.isdigit())

    def read_manifest(self, studio: str, model: str, number: int) -> dict[str, Any]:
        path = self.version_dir(studio, model, number) / VERSION_FILE
        try:
            data: dict[str, Any] = json.loads(path.read_text())
        except FileNotFoundError:
            raise VersionNotFound(f"model {model!r} has no version {number}") from None
        return data

    def get(self, studio: str, model: str, number: int, *, verify: bool = False) -> VersionInfo:
        manifest = self.read_manifest(studio, model, number)
        info = VersionInfo(number, self.version_dir(studio, model, number), manifest)
        if verify:
            self.verify(info)
        return info

    def verify(self, info: VersionInfo) -> None:
        """Recompute every file's sha256 against ``version.json``; raise :class:`IntegrityError`."""
        for rel, expected in info.manifest.get("files", {}).items():
            path = info.path / rel
            if not path.is_file():
                raise IntegrityError(f"version {info.number}: file {rel!r} is missing")
            actual = sha256_file(path)
            if actual != expected:
                raise IntegrityError(
                    f"version {info.number}: file {rel!r} has sha256 {actual}, "
                    f"recorded {expected}"
                )

    # --- aliases ---------------------------------------------------------------------------------
    def set_alias(self, studio: str, model: str, alias: str, number: int) -> None:
        """Point ``alias`` at version ``number`` (atomic replace: readers see old or new)."""
        _check_name("alias", alias)
        if alias.isdigit():
            raise StoreError("an alias cannot be a number (numbers name versions)")
        self.read_manifest(studio, model, number)  # raises VersionNotFound
        aliases = self.model_dir(studio, model) / "aliases"
        aliases.mkdir(parents=True, exist_ok=True)
        body = json.dumps({"version": int(number), "updated_at": datetime.now(UTC).isoformat()})
        fd, tmp = tempfile.mkstemp(prefix=f".{alias}-", dir=aliases)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(body)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, aliases / alias)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        _fsync_dir(aliases)

    def delete_alias(self, studio: str, model: str, alias: str) -> None:
        path = self.model_dir(studio, model) / "aliases" / _check_name("alias", alias)
        try:
            path.unlink()
        except FileNotFoundError:
            raise AliasNotFound(f"model {model!r} has no alias {alias!r}") from None

    def get_alias(self, studio: str, model: str, alias: str) -> int:
        path = self.model_dir(studio, model) / "aliases" / _check_name("alias", alias)
        try:
            return int(json.loads(path.read_text())["version"])
        except FileNotFoundError:
            raise AliasNotFound(f"model {model!r} has no alias {alias!r}") from None

    def list_aliases(self, studio: str, model: str) -> dict[str, int]:
        aliases = self.model_dir(studio, model) / "aliases"
        if not aliases.is_dir():
            return {}
        out = {}
        for p in sorted(aliases.iterdir()):
            if p.name.startswith("."):
                continue
            with contextlib.suppress(FileNotFoundError, ValueError, KeyError):
                out[p.name] = int(json.loads(p.read_text())["version"])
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
        """Remove abandoned staging folders (of ``key`` only, if given); return how many."""
        if not self.staging_root.is_dir():
            return 0
        now = time.time()
        removed = 0
        for p in self.staging_root.iterdir():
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

    def check_writable(self) -> None:
        """Raise if the store root cannot be written (for readiness checks)."""
        self.root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".ready-", dir=self.root)
        os.close(fd)
        os.unlink(tmp)
