"""A bounded local cache of objects fetched from S3 (files, or model versions as folders).

Objects in the bucket are written once and never changed, so a host keeps copies of what it
read (``CLOTHLAYER_DATA_DIR/cache`` for uploads, arrays and results, ``STORE_DIR`` for model
versions). :class:`LocalCache` bounds such a folder: once its entries add up to more than
``max_bytes``, the least recently used ones are deleted (a later read fetches them again).

An entry is a file, or with ``marker`` a folder holding a file of that name (a model version
and its ``version.json``). Its last use is its modification time, set by :meth:`LocalCache.use`
on every read (access times are unreliable: ``relatime`` and ``noatime`` mounts). Eviction is
safe for readers:

- a reader marks an entry used (:meth:`LocalCache.use`) under a shared ``flock`` of the
  cache's lock file, an eviction checks and deletes under the exclusive lock: an entry is
  either found used by the eviction (and kept) or already gone when the reader looks (which
  then fetches it again), never deleted between the reader's look and its use;
- entries used within ``min_idle_seconds`` are kept (the time a reader may take from getting a
  path to opening it), even when the cache stays over its limit meanwhile;
- entries this process has open or mapped (``/proc/self/fd``, ``/proc/self/maps``) are kept;
  another process that has one open keeps reading it after the deletion (POSIX unlink), and
  folders are renamed aside in one step before being removed, so no reader sees half of one.

Folders whose name starts with ``.`` (temporary downloads, staging) are not entries.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

#: Default bounds (settings ``S3_CACHE_MAX_BYTES``, ``S3_STORE_CACHE_MAX_BYTES``,
#: ``S3_CACHE_MIN_IDLE_SECONDS``): a few training sets' arrays and results; model versions are
#: a few MB to tens of MB each; ten minutes is far beyond the moment between a reader getting a
#: path and opening it (the service's readers open it at once).
DEFAULT_MAX_BYTES = 10 * 1024**3
DEFAULT_STORE_MAX_BYTES = 2 * 1024**3
DEFAULT_MIN_IDLE_SECONDS = 600.0

LOCK_FILE = ".lock"
#: Where evicted folders are renamed before they are removed.
TRASH = ".evicted"


@dataclass(frozen=True)
class Entry:
    path: Path
    size: int
    used: float  # modification time: the last use


def _open_here() -> set[str]:
    """Paths this process has open or mapped (Linux; empty elsewhere)."""
    paths: set[str] = set()
    with contextlib.suppress(OSError):
        for fd in os.listdir("/proc/self/fd"):
            with contextlib.suppress(OSError):
                paths.add(os.readlink(f"/proc/self/fd/{fd}"))
    with contextlib.suppress(OSError), open("/proc/self/maps") as maps:
        for line in maps:
            fields = line.split(maxsplit=5)
            if len(fields) == 6 and fields[5].startswith("/"):
                paths.add(fields[5].rstrip("\n"))
    return paths


class LocalCache:
    """Bounds the folder ``root`` to ``max_bytes`` by least-recent use (see the module doc)."""

    def __init__(self, root: Path | str, *, max_bytes: int = DEFAULT_MAX_BYTES,
                 min_idle_seconds: float = DEFAULT_MIN_IDLE_SECONDS,
                 marker: str | None = None) -> None:
        if max_bytes < 0 or min_idle_seconds < 0:
            raise ValueError(f"max_bytes ({max_bytes}) and min_idle_seconds "
                             f"({min_idle_seconds}) must not be negative")
        self.root = Path(root).resolve()  # as /proc/self/fd names open files
        self.max_bytes = max_bytes
        self.min_idle_seconds = min_idle_seconds
        self.marker = marker

    @contextlib.contextmanager
    def _locked(self, how: int) -> Iterator[None]:
        self.root.mkdir(parents=True, exist_ok=True)
        # a fresh open file per call: flock then excludes threads of one process as well
        fd = os.open(self.root / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, how)
            yield
        finally:
            os.close(fd)  # releases the lock

    def use(self, path: Path) -> bool:
        """Mark the entry at ``path`` used now; False if it is not there (fetch it, then call
        :meth:`added`)."""
        with self._locked(fcntl.LOCK_SH):
            try:
                os.utime(path)
            except FileNotFoundError:
                return False
            return self.marker is None or (path / self.marker).is_file()

    def added(self, path: Path) -> list[Path]:
        """An entry was put at ``path`` (fetched or written here): mark it used and evict what
        the limit asks, never ``path`` itself; the entries removed."""
        with contextlib.suppress(FileNotFoundError):
            os.utime(path)
        return self.evict(keep=path)

    def entries(self) -> list[Entry]:
        """Every entry with its size and last use (oldest first)."""
        found: list[Entry] = []
        if not self.root.is_dir():
            return found
        for folder, dirs, files in os.walk(self.root):
            dirs[:] = [d for d in dirs if not d.startswith(".")]
            here = Path(folder)
            if self.marker is None:
                for name in files:
                    if name == LOCK_FILE and here == self.root:
                        continue
                    with contextlib.suppress(FileNotFoundError):
                        st = (here / name).stat()
                        found.append(Entry(here / name, st.st_size, st.st_mtime))
            elif self.marker in files:
                dirs[:] = []
                with contextlib.suppress(FileNotFoundError):
                    size = sum(p.stat().st_size for p in here.rglob("*") if p.is_file())
                    found.append(Entry(here, size, here.stat().st_mtime))
        return sorted(found, key=lambda e: e.used)

    def size(self) -> int:
        return sum(e.size for e in self.entries())

    def evict(self, keep: Path | None = None) -> list[Path]:
        """Delete the least recently used entries until the cache holds at most ``max_bytes``,
        keeping those used within ``min_idle_seconds``, those open in this process and
        ``keep``."""
        removed: list[Path] = []
        trash: list[Path] = []
        with self._locked(fcntl.LOCK_EX):
            entries = self.entries()
            total = sum(e.size for e in entries)
            if total <= self.max_bytes:
                return removed
            now = time.time()
            busy = _open_here()
            kept = keep.resolve() if keep is not None else None
            for entry in entries:
                if total <= self.max_bytes:
                    break
                if now - entry.used < self.min_idle_seconds:
                    break  # oldest first: every later entry was used more recently
                prefix = f"{entry.path}{os.sep}"
                if entry.path == kept or any(p == str(entry.path) or p.startswith(prefix)
                                             for p in busy):
                    continue
                try:
                    if self.marker is None:
                        entry.path.unlink()
                    else:  # aside in one rename, removed after the lock is released
                        aside = Path(tempfile.mkdtemp(prefix="evict-", dir=self._trash_root()))
                        os.rename(entry.path, aside / "v")
                        trash.append(aside)
                except FileNotFoundError:
                    continue
                total -= entry.size
                removed.append(entry.path)
        if trash:  # with any left by a process that died before removing its own
            shutil.rmtree(self.root / TRASH, ignore_errors=True)
        return removed

    def _trash_root(self) -> Path:
        trash = self.root / TRASH
        trash.mkdir(parents=True, exist_ok=True)
        return trash
