"""Where the service keeps its files (uploads, canonical sequence arrays, synthesis results).

Keys are ``/``-separated and relative to the storage's root, e.g. ``uploads/<studio>/<id>``,
``sequences/<studio>/<dataset>/<id>.npz``, ``results/<studio>/<id>/clothing.npz``. Every object
but an upload in progress is written once, whole, and never changed: readers may keep a copy.

Two backends: :class:`LocalFiles` (a folder: today's ``data_dir`` layout and behaviour) and
:class:`models_store.s3files.S3Files` (S3-compatible object storage). Both offer the same
resumable writes for tus uploads (:meth:`Files.begin`, :meth:`Files.append`,
:meth:`Files.finish`, :meth:`Files.abort`): a folder appends to ``<key>.part``, S3 uploads the
bytes as the parts of a multipart upload. What a backend needs to find an upload in progress
again is a small JSON ``state`` the caller records with the upload's offset (the database row),
so that any process can resume it.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import tempfile
from abc import ABC, abstractmethod
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

#: Blocks read when streaming a file to a client.
STREAM_BLOCK = 1024 * 1024


class UploadBusy(Exception):
    """Another write to this upload is in progress."""


class UploadCorrupted(Exception):
    """An upload's stored bytes no longer match what was recorded (on S3: a recorded part
    overwritten by a concurrent chunk); it cannot be resumed."""


class Appender(ABC):
    """One chunk of a resumable upload being written at ``start``.

    :meth:`write` the bytes, then :meth:`commit` them (all of them, or none: a chunk refused
    by its checksum or cut by an error is dropped whole) and record the returned state with
    the new offset; :meth:`rollback` undoes a commit the record refused. :meth:`close` always.
    """

    start: int
    length: int

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Append ``data`` (the caller checks it stays within the upload's length)."""

    @abstractmethod
    def commit(self, keep: bool) -> dict[str, Any]:
        """Keep what was written (or drop it when ``keep`` is False): the state to record."""

    @abstractmethod
    def rollback(self) -> None:
        """Forget a commit whose record failed: the upload stays at ``start``."""

    @abstractmethod
    def close(self) -> None:
        """Release the upload (locks, buffers)."""


class Files(ABC):
    """The service's files by key (see the module doc)."""

    #: A local folder for temporary files; :meth:`put` moves a file written under it into place.
    tmp_root: Path

    @contextlib.contextmanager
    def tmp_dir(self) -> Iterator[Path]:
        """A fresh local folder (under :attr:`tmp_root`), removed afterwards."""
        self.tmp_root.mkdir(parents=True, exist_ok=True)
        path = Path(tempfile.mkdtemp(dir=self.tmp_root))
        try:
            yield path
        finally:
            shutil.rmtree(path, ignore_errors=True)

    # --- whole objects -----------------------------------------------------------------------
    @abstractmethod
    def put(self, key: str, src: Path) -> None:
        """Store the local file ``src`` (consumed) at ``key`` in one step: readers see no
        object or the whole one."""

    @abstractmethod
    def size(self, key: str) -> int:
        """The object's size in bytes; :class:`FileNotFoundError` if absent."""

    @abstractmethod
    def read_bytes(self, key: str) -> bytes:
        """The object's bytes; :class:`FileNotFoundError` if absent."""

    def exists(self, key: str) -> bool:
        try:
            self.size(key)
        except FileNotFoundError:
            return False
        return True

    @abstractmethod
    def local(self, key: str) -> Path:
        """A local path holding the object's bytes (the file itself, or a cached copy fetched
        once: objects are never rewritten); :class:`FileNotFoundError` if absent."""

    @abstractmethod
    def materialize(self, key: str, dest: Path) -> None:
        """Put the object's bytes at the local path ``dest`` (a link to the file in a folder,
        a download on S3); :class:`FileNotFoundError` if absent."""

    @abstractmethod
    def local_path(self, key: str) -> Path:
        """Where :meth:`local` keeps the object's bytes (fetched or not)."""

    @abstractmethod
    def local_file(self, key: str) -> Path | None:
        """The object's own local path when the backend is a folder, else None."""

    @abstractmethod
    def stream(self, key: str) -> tuple[Iterator[bytes], int]:
        """The object's bytes in blocks, and its size; :class:`FileNotFoundError` if absent."""

    @abstractmethod
    def delete(self, key: str) -> None:
        """Remove the object (nothing if absent)."""

    # --- resumable uploads -------------------------------------------------------------------
    @abstractmethod
    def begin(self, key: str, length: int) -> dict[str, Any]:
        """Start a resumable upload of ``length`` bytes to ``key``: the state to record."""

    @abstractmethod
    def append(self, key: str, state: dict[str, Any], start: int, length: int) -> Appender:
        """Write the chunk starting at ``start`` (the recorded offset); :class:`UploadBusy`
        when another chunk of this upload is being written."""

    @abstractmethod
    def recorded_offset(self, key: str, state: dict[str, Any], offset: int) -> int:
        """The offset the stored bytes support (at most ``offset``, the recorded one)."""

    @abstractmethod
    def seal(self, key: str, state: dict[str, Any]) -> None:
        """Every byte is in: make them durable and check them against ``state``
        (:class:`UploadCorrupted`), before the upload is recorded complete."""

    @abstractmethod
    def finish(self, key: str, state: dict[str, Any]) -> None:
        """Make the sealed upload's object at ``key`` exist, in one step. Idempotent: called
        once the upload is recorded complete, and again by readers that find no object (the
        process that recorded it died before finishing it)."""

    @abstractmethod
    def abort(self, key: str, state: dict[str, Any]) -> None:
        """Drop an upload in progress (terminated or expired) and everything it stored."""


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class LocalFiles(Files):
    """Files in a folder (``data_dir``), uploads appended to ``<key>.part``.

    An upload's chunk is written into ``.part`` under an exclusive ``flock`` (two PATCHes to
    one upload cannot interleave, even from two API processes) and not fsynced: the offset is
    recorded after the bytes are written, so a crashed process leaves bytes past the offset
    (cut off by the next chunk), and an operating system that lost unsynced pages leaves a
    ``.part`` shorter than the offset, which :meth:`recorded_offset` reports so that the client
    resumes from there. The last chunk fsyncs the file once (:meth:`seal`); once the upload
    is recorded complete, :meth:`finish` renames it to its final name and fsyncs the folder.
    """

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.tmp_root = self.root / ".tmp"

    def path(self, key: str) -> Path:
        return self.root / key

    def put(self, key: str, src: Path) -> None:
        target = self.path(key)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, target)

    def size(self, key: str) -> int:
        return self.path(key).stat().st_size

    def read_bytes(self, key: str) -> bytes:
        return self.path(key).read_bytes()

    def local(self, key: str) -> Path:
        path = self.path(key)
        if not path.is_file():
            raise FileNotFoundError(key)
        return path

    def materialize(self, key: str, dest: Path) -> None:
        path = self.local(key)
        try:
            os.link(path, dest)
        except OSError:
            os.symlink(path, dest)

    def local_path(self, key: str) -> Path:
        return self.path(key)

    def local_file(self, key: str) -> Path | None:
        return self.path(key)

    def stream(self, key: str) -> tuple[Iterator[bytes], int]:
        path = self.path(key)
        size = path.stat().st_size

        def blocks() -> Iterator[bytes]:
            with open(path, "rb") as f:
                while block := f.read(STREAM_BLOCK):
                    yield block

        return blocks(), size

    def delete(self, key: str) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.path(key).unlink()

    def _part(self, key: str) -> Path:
        return self.path(key).with_name(self.path(key).name + ".part")

    def begin(self, key: str, length: int) -> dict[str, Any]:
        part = self._part(key)
        part.parent.mkdir(parents=True, exist_ok=True)
        part.touch()
        return {}

    def append(self, key: str, state: dict[str, Any], start: int, length: int) -> Appender:
        f = open(self._part(key), "r+b")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            raise UploadBusy(key) from None
        # the recorded offset is the truth: bytes past it are leftovers of a crash or a refusal
        f.truncate(start)
        f.seek(start)
        return _LocalAppender(f, start, length)

    def recorded_offset(self, key: str, state: dict[str, Any], offset: int) -> int:
        try:
            return min(offset, self._part(key).stat().st_size)
        except FileNotFoundError:
            return offset  # finished (renamed) meanwhile, or terminated: nothing to correct

    def seal(self, key: str, state: dict[str, Any]) -> None:
        with open(self._part(key), "rb") as f:
            os.fsync(f.fileno())

    def finish(self, key: str, state: dict[str, Any]) -> None:
        part, target = self._part(key), self.path(key)
        try:
            os.replace(part, target)
        except FileNotFoundError:
            if target.is_file():
                return  # finished already
            raise
        _fsync_dir(target.parent)

    def abort(self, key: str, state: dict[str, Any]) -> None:
        for path in (self._part(key), self.path(key)):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()


class _LocalAppender(Appender):
    def __init__(self, file: BinaryIO, start: int, length: int) -> None:
        self.file, self.start, self.length = file, start, length
        self.written = 0

    def write(self, data: bytes) -> None:
        self.file.write(data)
        self.written += len(data)

    def commit(self, keep: bool) -> dict[str, Any]:
        if not keep:
            self.file.truncate(self.start)
        self.file.flush()  # into the page cache: no fsync per chunk (see LocalFiles)
        return {}

    def rollback(self) -> None:
        self.file.truncate(self.start)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            fcntl.flock(self.file.fileno(), fcntl.LOCK_UN)
        self.file.close()
