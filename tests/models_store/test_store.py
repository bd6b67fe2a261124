"""The versioned store: atomic publication, idempotence on a key, aliases, checksums.

Every test runs on both backends: the local folder and S3 (moto's server, a real HTTP
endpoint in its own process). ``Backend.store()`` gives a second store on the same storage with
its own local folder where that differs (S3: another host's cache), ``tamper`` changes a stored
file behind the store's back.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from models_store import AliasNotFound, IntegrityError, ModelStore, StoreError, VersionNotFound
from tests.s3server import CREDENTIALS, S3Server


class Backend:
    """One storage backend under test, fresh for each test."""

    def __init__(self, name: str, tmp_path: Path, s3: S3Server | None) -> None:
        self.name, self.tmp_path, self.s3 = name, tmp_path, s3
        self.prefix = s3.new_prefix() if s3 is not None else ""
        self.client = s3.client() if s3 is not None else None
        self._stores = 0

    def store(self, root: Path | None = None) -> ModelStore:
        """A store on this backend; on S3 each one has its own cache unless ``root`` is given."""
        if self.s3 is None:  # one folder: every store on it is the same store
            return ModelStore(self.tmp_path / "store")
        from models_store.s3 import S3Storage

        self._stores += 1
        root = root or self.tmp_path / f"cache{self._stores}"
        return ModelStore(S3Storage(self.client, self.s3.bucket, prefix=self.prefix,
                                    cache_dir=root, sweep_interval_seconds=0.0))

    def object_keys(self) -> list[str]:
        """Every object of this test on S3, relative to its prefix."""
        assert self.s3 is not None and self.client is not None
        out = self.client.list_objects_v2(Bucket=self.s3.bucket, Prefix=self.prefix + "/")
        return sorted(o["Key"][len(self.prefix) + 1:] for o in out.get("Contents", []))

    def tamper(self, store: ModelStore, info: Any, rel: str, data: bytes | None) -> None:
        """Replace (or with None, remove) a published file where the backend keeps it."""
        if self.s3 is None:
            path = info.path / rel
            path.unlink() if data is None else path.write_bytes(data)
            return
        assert self.client is not None
        key = f"{self.prefix}/studio/skirt/{info.manifest['objects']}/{rel}"
        if data is None:
            self.client.delete_object(Bucket=self.s3.bucket, Key=key)
        else:
            self.client.put_object(Bucket=self.s3.bucket, Key=key, Body=data)

    def child_options(self, root: Path, key: str, ready: Path) -> dict[str, Any]:
        options: dict[str, Any] = {"backend": self.name, "root": str(root), "key": key,
                                   "ready": str(ready)}
        if self.s3 is not None:
            options.update(endpoint_url=self.s3.endpoint_url, bucket=self.s3.bucket,
                           prefix=self.prefix, credentials=CREDENTIALS)
        return options


@pytest.fixture(params=["local", "s3"])
def backend(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Backend]:
    s3 = request.getfixturevalue("s3_server") if request.param == "s3" else None
    yield Backend(request.param, tmp_path, s3)


def _publish(store: ModelStore, key: str, content: bytes = b"weights") -> int:
    with store.staging(key) as staged:
        (staged / "arrays.npz").write_bytes(content)
        (staged / "sub").mkdir()
        (staged / "sub" / "x.json").write_text("{}")
        return store.publish("studio", "skirt", staged, key=key,
                             record={"dataset_hash": "abc", "metrics": {"e": 1.0}}).number


def test_versions_are_numbered_and_immutable(backend: Backend) -> None:
    store = backend.store()
    assert _publish(store, "job1") == 1
    assert _publish(store, "job2", b"second") == 2
    info = store.get("studio", "skirt", 2, verify=True)
    assert info.manifest["files"].keys() == {"arrays.npz", "sub/x.json"}
    assert info.manifest["dataset_hash"] == "abc" and info.manifest["key"] == "job2"
    assert (info.path / "arrays.npz").read_bytes() == b"second"
    assert json.loads((info.path / "version.json").read_text()) == info.manifest
    assert store.list_versions("studio", "skirt") == [1, 2]
    assert list(store.staging_root.iterdir()) == []
    # another process (on S3: another host, with an empty cache) reads the same versions
    other = backend.store()
    assert other.list_versions("studio", "skirt") == [1, 2]
    assert (other.version_dir("studio", "skirt", 1) / "arrays.npz").read_bytes() == b"weights"


def test_publishing_a_key_twice_returns_the_first_version(backend: Backend) -> None:
    store = backend.store()
    assert _publish(store, "job1") == 1
    assert _publish(store, "job1", b"other") == 1
    assert backend.store().list_versions("studio", "skirt") == [1]
    assert store.find_by_key("studio", "skirt", "job1").number == 1  # type: ignore[union-attr]


def test_a_failed_write_leaves_nothing(backend: Backend) -> None:
    store = backend.store()
    with pytest.raises(RuntimeError), store.staging("job1") as staged:
        (staged / "half").write_bytes(b"...")
        raise RuntimeError("killed")
    assert store.list_versions("studio", "skirt") == []
    assert list(store.staging_root.iterdir()) == []
    with pytest.raises(VersionNotFound):
        store.get("studio", "skirt", 1)


def test_abandoned_staging_is_cleaned(backend: Backend) -> None:
    store = backend.store()
    store.staging_root.mkdir(parents=True)
    (store.staging_root / "job9-abc").mkdir()
    (store.staging_root / "other-abc").mkdir()
    assert store.clean_staging(key="job9") == 1
    assert [p.name for p in store.staging_root.iterdir()] == ["other-abc"]


def test_concurrent_publishers_get_distinct_numbers(backend: Backend) -> None:
    # on S3, each thread a separate store with its own cache, as workers on several hosts
    stores = [backend.store() for _ in range(8)] if backend.s3 else [backend.store()] * 8
    numbers: list[int] = []
    lock = threading.Lock()

    def run(i: int) -> None:
        n = _publish(stores[i], f"job{i}", f"weights {i}".encode())
        with lock:
            numbers.append(n)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(numbers) == list(range(1, 9))
    reader = backend.store()
    keys = {reader.get("studio", "skirt", n, verify=True).manifest["key"] for n in numbers}
    assert keys == {f"job{i}" for i in range(8)}  # each number is one publisher's, files intact
    for n in numbers:
        info = reader.get("studio", "skirt", n)
        i = info.manifest["key"].removeprefix("job")
        assert (info.path / "arrays.npz").read_bytes() == f"weights {i}".encode()


def test_aliases_move_atomically(backend: Backend) -> None:
    store = backend.store()
    _publish(store, "a")
    _publish(store, "b")
    store.set_alias("studio", "skirt", "production", 1)
    assert store.resolve("studio", "skirt", "production") == 1
    store.set_alias("studio", "skirt", "production", 2)
    assert store.list_aliases("studio", "skirt") == {"production": 2}
    assert backend.store().resolve("studio", "skirt", "production") == 2
    assert store.resolve("studio", "skirt", "1") == 1
    with pytest.raises(VersionNotFound):
        store.set_alias("studio", "skirt", "candidate", 7)
    with pytest.raises(StoreError):
        store.set_alias("studio", "skirt", "12", 1)
    store.delete_alias("studio", "skirt", "production")
    with pytest.raises(AliasNotFound):
        store.resolve("studio", "skirt", "production")
    with pytest.raises(AliasNotFound):
        store.delete_alias("studio", "skirt", "production")
    assert store.list_aliases("studio", "skirt") == {}
    if backend.s3 is None:  # no temporary file left beside the aliases
        assert list((store.model_dir("studio", "skirt") / "aliases").iterdir()) == []
    else:
        assert not [k for k in backend.object_keys() if "/aliases/" in k]


def test_tampering_is_detected(backend: Backend) -> None:
    store = backend.store()
    _publish(store, "a")
    info = store.get("studio", "skirt", 1)
    (info.path / "arrays.npz").write_bytes(b"tampered")  # the local copy
    with pytest.raises(IntegrityError, match="arrays.npz"):
        store.verify(info)
    (info.path / "arrays.npz").unlink()
    with pytest.raises(IntegrityError, match="missing"):
        store.verify(info)
    assert json.loads((info.path / "version.json").read_text())["number"] == 1
    if backend.s3 is not None:  # the stored object: refused when a reader fetches it
        backend.tamper(store, info, "arrays.npz", b"tampered")
        with pytest.raises(IntegrityError, match="arrays.npz"):
            backend.store().get("studio", "skirt", 1)
        backend.tamper(store, info, "arrays.npz", b"weights")  # as published
        backend.store().get("studio", "skirt", 1, verify=True)
        backend.tamper(store, info, "sub/x.json", None)
        with pytest.raises(IntegrityError, match="missing"):
            backend.store().get("studio", "skirt", 1)
        # nothing half-fetched is left in the cache
        cache = backend.store()
        with pytest.raises(IntegrityError):
            cache.get("studio", "skirt", 1)
        assert not (cache.root / "studio").exists()
        assert list(cache.staging_root.iterdir()) == []


@pytest.mark.parametrize("bad", ["..", "../x", "a/b", "", ".hidden", "x" * 200])
def test_names_cannot_escape_the_root(tmp_path: Path, bad: str) -> None:
    with pytest.raises(StoreError):
        ModelStore(tmp_path).model_dir("studio", bad)


def test_a_publisher_killed_mid_publish_leaves_no_version(backend: Backend) -> None:
    """SIGKILL once every artifact is stored and before the manifest: no version is visible,
    the retry (same key) publishes version 1 and cleaning leaves nothing else behind."""
    root = backend.tmp_path / ("worker" if backend.s3 else "store")
    ready = backend.tmp_path / "ready"
    child = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("killed_publisher.py")),
         json.dumps(backend.child_options(root, "job1", ready))],
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])},
    )
    try:
        while not ready.exists():
            assert child.poll() is None, "the publisher exited before it was killed"
            time.sleep(0.05)
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert ready.read_text() == "studio/skirt/versions/1"
    store = backend.store(root)  # the retry runs where the killed attempt ran
    if backend.s3 is not None:  # its files were uploaded, its manifest never written
        assert [k for k in backend.object_keys() if "/objects/" in k]
        assert not [k for k in backend.object_keys() if "/versions/" in k]
    assert store.list_versions("studio", "skirt") == []
    assert store.find_by_key("studio", "skirt", "job1") is None
    with pytest.raises(VersionNotFound):
        store.get("studio", "skirt", 1)
    assert [p.name.startswith("job1-") for p in store.staging_root.iterdir()] == [True]

    assert store.clean_staging(key="job1") >= 1
    assert list(store.staging_root.iterdir()) == []
    if backend.s3 is not None:
        assert backend.object_keys() == []
    assert _publish(store, "job1") == 1
    assert backend.store().get("studio", "skirt", 1, verify=True).manifest["key"] == "job1"


def test_s3_refuses_a_second_manifest_for_one_number(s3_server: S3Server,
                                                     tmp_path: Path) -> None:
    """The conditional write the numbering stands on, as this S3 endpoint honours it."""
    backend = Backend("s3", tmp_path, s3_server)
    store = backend.store()
    store.check_writable()  # probes If-None-Match itself, and refuses an endpoint ignoring it
    _publish(store, "a")
    staged = tmp_path / "unused"
    assert not store.storage.create_version("studio/skirt/versions/1", staged, b"{}")
    assert store.read_manifest("studio", "skirt", 1)["key"] == "a"
    assert not [k for k in backend.object_keys() if k.startswith(".ready/")]


def test_s3_cleaning_keeps_published_files(s3_server: S3Server, tmp_path: Path) -> None:
    backend = Backend("s3", tmp_path, s3_server)
    store = backend.store()
    _publish(store, "a")
    with store.staging("b") as staged:  # uploaded, then the publisher died
        (staged / "arrays.npz").write_bytes(b"orphan")
        store.storage.upload(staged, "studio/skirt")
    assert len([k for k in backend.object_keys() if "/objects/" in k]) == 3
    assert store.clean_staging(older_than_seconds=3600) == 0  # too recent: may be in flight
    assert store.clean_staging() == 1
    assert len([k for k in backend.object_keys() if "/objects/" in k]) == 2
    backend.store().get("studio", "skirt", 1, verify=True)


def test_s3_bucket_sweeps_are_rate_limited(s3_server: S3Server, tmp_path: Path) -> None:
    """The reaper cleans every few seconds; listing the whole bucket that often would cost
    more than the orphans it finds, so a keyless sweep runs at most once an interval (a
    job's own retry, with its key, always cleans)."""
    from models_store.s3 import S3Storage

    backend = Backend("s3", tmp_path, s3_server)
    store = ModelStore(S3Storage(backend.client, s3_server.bucket, prefix=backend.prefix,
                                 cache_dir=tmp_path / "c", sweep_interval_seconds=3600))
    for key in ("a", "b"):
        with store.staging(key) as staged:
            (staged / "arrays.npz").write_bytes(b"orphan")
            store.storage.upload(staged, "studio/skirt")
        assert store.clean_staging() == (1 if key == "a" else 0)
    assert store.clean_staging(key="b") == 1
    assert backend.object_keys() == []


def test_s3_cache_follows_the_bucket(s3_server: S3Server, tmp_path: Path) -> None:
    """A cached copy is used only while it is the stored version: the same cache folder on a
    bucket emptied and published again (or on another prefix) fetches the new version 1."""
    first, second = Backend("s3", tmp_path, s3_server), Backend("s3", tmp_path, s3_server)
    cache = tmp_path / "shared-cache"
    _publish(first.store(cache), "a", b"first")
    assert (first.store(cache).version_dir("studio", "skirt", 1) / "arrays.npz"
            ).read_bytes() == b"first"
    _publish(second.store(tmp_path / "elsewhere"), "b", b"second")
    info = second.store(cache).get("studio", "skirt", 1, verify=True)
    assert info.manifest["key"] == "b" and (info.path / "arrays.npz").read_bytes() == b"second"
    assert list((cache / ".staging").iterdir()) == []


def test_s3_reads_each_manifest_once_per_process(s3_server: S3Server, tmp_path: Path) -> None:
    """Every training looks for its job's version among the model's (find_by_key) and cleans
    its key's leftovers: on S3 that was one GET per version per call (about 2 s per training
    at 100 versions on moto). Manifests never change, so a process reads each once, and a
    clean-up with no leftover tree reads none."""
    backend = Backend("s3", tmp_path, s3_server)
    publisher = backend.store()
    for i in range(5):
        _publish(publisher, f"k{i}")
    reader = backend.store()  # another host: same bucket (and client), its own process state
    gets: list[str] = []
    backend.client.meta.events.register(  # a real client's own event: the GETs it sends
        "provide-client-params.s3.GetObject", lambda params, **_: gets.append(params["Key"]))
    assert reader.find_by_key("studio", "skirt", "absent") is None
    assert len(gets) == 5 and all(k.endswith("/version.json") for k in gets)
    assert reader.find_by_key("studio", "skirt", "k3").number == 4  # type: ignore[union-attr]
    assert reader.clean_staging(key="absent") == 0
    assert reader.get("studio", "skirt", 2, verify=True).manifest["key"] == "k1"
    assert [k for k in gets if k.endswith("/version.json")] == gets[:5]  # none read again
    del gets[:]  # the publisher knows its own manifests without reading them back
    assert publisher.find_by_key("studio", "skirt", "k4").number == 5  # type: ignore[union-attr]
    assert gets == []
