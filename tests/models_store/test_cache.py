"""The bounded local cache of S3 objects (models_store.cache): least recently used evicted
first, never an entry used within the idle time, open in this process or being marked used;
on S3Files (the service's files) and S3Storage (model versions) through moto's server.

Last uses are set with ``os.utime`` to fixed past times, so no test waits for the clock."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from models_store import ModelStore
from models_store.cache import LocalCache
from tests.s3server import CREDENTIALS, S3Server

HOUR = 3600.0


def _entry(root: Path, rel: str, size: int, age: float) -> Path:
    """A cached file of ``size`` bytes last used ``age`` seconds ago."""
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x" * size)
    _aged(path, age)
    return path


def _aged(path: Path, age: float) -> None:
    t = time.time() - age
    os.utime(path, (t, t))


def test_least_recently_used_files_go_first(tmp_path: Path) -> None:
    cache = LocalCache(tmp_path, max_bytes=250, min_idle_seconds=HOUR)
    old = _entry(tmp_path, "sequences/s/d/a.npz", 100, 5 * HOUR)
    mid = _entry(tmp_path, "sequences/s/d/b.npz", 100, 4 * HOUR)
    new = _entry(tmp_path, "results/s/r/clothing.npz", 100, 3 * HOUR)
    _entry(tmp_path, ".tmp/download", 1000, 9 * HOUR)  # in progress: not an entry
    assert cache.size() == 300
    assert cache.use(old)  # read again: now the most recently used
    assert cache.evict() == [mid]
    assert old.exists() and new.exists() and not mid.exists()
    assert (tmp_path / ".tmp/download").exists()
    assert cache.evict() == []  # within the bound
    assert not cache.use(mid)  # gone: the reader fetches it again


def test_recently_used_and_open_files_are_kept_over_the_bound(tmp_path: Path) -> None:
    cache = LocalCache(tmp_path, max_bytes=0, min_idle_seconds=HOUR)
    recent = _entry(tmp_path, "results/s/r1/clothing.npz", 10, 60)  # used a minute ago
    opened = _entry(tmp_path, "results/s/r2/clothing.npz", 10, 2 * HOUR)
    mapped = _entry(tmp_path, "results/s/r3/clothing.npy", 0, 2 * HOUR)
    np.save(mapped, np.arange(1000.0))
    _aged(mapped, 2 * HOUR)
    idle = _entry(tmp_path, "results/s/r4/clothing.npz", 10, 3 * HOUR)
    with open(opened, "rb"):
        array = np.load(mapped, mmap_mode="r")  # mapped, no file descriptor left open
        assert cache.evict() == [idle]
        assert recent.exists() and opened.exists() and mapped.exists()
        del array
    assert cache.evict() == [opened, mapped]  # closed and unmapped: the idle ones go
    assert recent.exists() and cache.size() == 10


def test_another_process_reading_an_evicted_file_reads_it_whole(tmp_path: Path) -> None:
    """Eviction deletes the name; a reader that had the file open keeps its bytes."""
    data = bytes(range(256)) * 4096
    path = tmp_path / "sequences/s/d/a.npz"
    path.parent.mkdir(parents=True)
    path.write_bytes(data)
    reader = subprocess.Popen(
        [sys.executable, "-c",
         "import sys; f = open(sys.argv[1], 'rb'); print('open', flush=True); "
         "sys.stdin.readline(); sys.stdout.buffer.write(f.read())", str(path)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert reader.stdout is not None and reader.stdin is not None
    assert reader.stdout.readline() == b"open\n"
    _aged(path, 2 * HOUR)
    assert LocalCache(tmp_path, max_bytes=0, min_idle_seconds=HOUR).evict() == [path]
    assert not path.exists()
    out, _ = reader.communicate(b"go\n", timeout=60)
    assert out == data


def test_an_entry_marked_used_is_never_evicted_under_its_reader(tmp_path: Path) -> None:
    """A reader marks an idle entry used and opens it while another thread evicts without a
    pause: the entry is either gone when the reader marks it (it fetches it again) or kept,
    never deleted between the mark and the open. (The window the lock closes, between an
    eviction's look at the last use and its delete, is too narrow to hit here without the
    lock: this checks that marking and evicting side by side lose no reader.)"""
    path = tmp_path / "results/s/r/clothing.npz"
    path.parent.mkdir(parents=True)
    reader_cache = LocalCache(tmp_path, max_bytes=0, min_idle_seconds=HOUR)
    evictor = LocalCache(tmp_path, max_bytes=0, min_idle_seconds=HOUR)
    stop = threading.Event()
    evicted: list[int] = []
    failures: list[BaseException] = []

    def evict() -> None:
        while not stop.is_set():
            evicted.append(len(evictor.evict()))

    thread = threading.Thread(target=evict)
    thread.start()
    refetched = kept = 0
    try:
        for _ in range(1000):
            if not path.exists():
                path.write_bytes(b"payload")
            try:
                _aged(path, 2 * HOUR)  # idle: the evictor may take it from here on
            except FileNotFoundError:
                refetched += 1
                continue
            if reader_cache.use(path):
                try:
                    assert path.read_bytes() == b"payload"
                    kept += 1
                except FileNotFoundError as exc:
                    failures.append(exc)
            else:
                refetched += 1
    finally:
        stop.set()
        thread.join(30)
    assert failures == []
    assert kept + refetched == 1000 and sum(evicted) >= refetched


def test_versions_are_evicted_whole(tmp_path: Path) -> None:
    cache = LocalCache(tmp_path, max_bytes=150, min_idle_seconds=HOUR, marker="version.json")
    versions = []
    for n, age in ((1, 3 * HOUR), (2, 2 * HOUR), (3, HOUR + 60)):
        v = tmp_path / f"studio/skirt/versions/{n}"
        _entry(v, "arrays.npz", 60, age)
        _entry(v, "version.json", 10, age)
        _aged(v, age)
        versions.append(v)
    (tmp_path / ".staging/fetch-x").mkdir(parents=True)  # a fetch in progress
    _entry(tmp_path, ".staging/fetch-x/version.json", 1000, 9 * HOUR)
    assert cache.size() == 210
    assert cache.evict() == [versions[0]]
    assert not versions[0].exists() and versions[1].is_dir() and versions[2].is_dir()
    assert not (tmp_path / ".evicted").exists()  # renamed aside, then removed
    assert (tmp_path / ".staging/fetch-x/version.json").exists()


def test_bounds_must_not_be_negative(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="max_bytes"):
        LocalCache(tmp_path, max_bytes=-1)


# --- on S3 --------------------------------------------------------------------------------------

@pytest.mark.slow
def test_s3_files_cache_stays_bounded(s3_server: S3Server, tmp_path: Path) -> None:
    """Local copies beyond the bound are evicted least recently used first, and a read of an
    evicted object fetches it again from the bucket."""
    from models_store.s3files import S3Files

    def files(host: str) -> S3Files:
        return S3Files.connect(s3_server.bucket, cache_dir=tmp_path / host, prefix=prefix,
                               endpoint_url=s3_server.endpoint_url,
                               region=CREDENTIALS["region_name"],
                               access_key_id=CREDENTIALS["aws_access_key_id"],
                               secret_access_key=CREDENTIALS["aws_secret_access_key"],
                               cache_max_bytes=2500, cache_min_idle_seconds=HOUR)

    prefix = s3_server.new_prefix()
    writer, reader = files("writer"), files("reader")
    keys = [f"sequences/s/d/{i}.npz" for i in range(3)]
    for i, key in enumerate(keys):
        with writer.tmp_dir() as tmp:
            (tmp / "f").write_bytes(bytes([i]) * 1000)
            writer.put(key, tmp / "f")  # the writer's copy is cached (and counted) too
    assert writer.cache.size() == 3000  # over the bound, but every copy was just used
    first, second = reader.local(keys[0]), reader.local(keys[1])
    _aged(first, 3 * HOUR)
    _aged(second, 2 * HOUR)
    assert reader.local(keys[0]) == first  # read again: second is now the older
    reader.local(keys[2])
    assert first.exists() and not second.exists() and reader.cache.size() == 2000
    assert reader.local(keys[1]).read_bytes() == bytes([1]) * 1000  # fetched again


@pytest.mark.slow
def test_s3_store_cache_stays_bounded(s3_server: S3Server, tmp_path: Path) -> None:
    """Cached versions beyond the bound are evicted least recently used first; an evicted
    version is fetched again, checksums verified, on its next read."""
    from models_store.s3 import S3Storage

    client, prefix = s3_server.client(), s3_server.new_prefix()

    def store(host: str) -> ModelStore:
        return ModelStore(S3Storage(client, s3_server.bucket, prefix=prefix,
                                    cache_dir=tmp_path / host, cache_max_bytes=5000,
                                    cache_min_idle_seconds=HOUR))

    publisher = store("publisher")
    for i in range(3):
        with publisher.staging(f"k{i}") as staged:
            (staged / "arrays.npz").write_bytes(bytes([i]) * 2000)
            publisher.publish("studio", "skirt", staged, key=f"k{i}", record={})
    reader = store("reader")
    v1, v2 = (reader.get("studio", "skirt", n).path for n in (1, 2))
    _aged(v1, 3 * HOUR)
    _aged(v2, 2 * HOUR)
    assert reader.get("studio", "skirt", 1).path == v1  # read again: v2 is now the older
    reader.get("studio", "skirt", 3)
    assert v1.is_dir() and not v2.exists()
    again = reader.get("studio", "skirt", 2, verify=True)
    assert (again.path / "arrays.npz").read_bytes() == bytes([1]) * 2000
