"""The versioned store: atomic publication, idempotence on a key, aliases, checksums."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from models_store import AliasNotFound, IntegrityError, ModelStore, StoreError, VersionNotFound


def _publish(store: ModelStore, key: str, content: bytes = b"weights") -> int:
    with store.staging(key) as staged:
        (staged / "arrays.npz").write_bytes(content)
        (staged / "sub").mkdir()
        (staged / "sub" / "x.json").write_text("{}")
        return store.publish("studio", "skirt", staged, key=key,
                             record={"dataset_hash": "abc", "metrics": {"e": 1.0}}).number


def test_versions_are_numbered_and_immutable(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    assert _publish(store, "job1") == 1
    assert _publish(store, "job2") == 2
    info = store.get("studio", "skirt", 2, verify=True)
    assert info.manifest["files"].keys() == {"arrays.npz", "sub/x.json"}
    assert info.manifest["dataset_hash"] == "abc" and info.manifest["key"] == "job2"
    assert store.list_versions("studio", "skirt") == [1, 2]
    assert list(store.staging_root.iterdir()) == []


def test_publishing_a_key_twice_returns_the_first_version(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    assert _publish(store, "job1") == 1
    assert _publish(store, "job1", b"other") == 1
    assert store.list_versions("studio", "skirt") == [1]
    assert store.find_by_key("studio", "skirt", "job1").number == 1  # type: ignore[union-attr]


def test_a_failed_write_leaves_nothing(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    with pytest.raises(RuntimeError), store.staging("job1") as staged:
        (staged / "half").write_bytes(b"...")
        raise RuntimeError("killed")
    assert store.list_versions("studio", "skirt") == []
    assert list(store.staging_root.iterdir()) == []


def test_abandoned_staging_is_cleaned(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    store.staging_root.mkdir(parents=True)
    (store.staging_root / "job9-abc").mkdir()
    (store.staging_root / "other-abc").mkdir()
    assert store.clean_staging(key="job9") == 1
    assert [p.name for p in store.staging_root.iterdir()] == ["other-abc"]


def test_concurrent_publishers_get_distinct_numbers(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    numbers: list[int] = []
    lock = threading.Lock()

    def run(i: int) -> None:
        n = _publish(store, f"job{i}")
        with lock:
            numbers.append(n)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(numbers) == list(range(1, 9))


def test_aliases_move_atomically(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    _publish(store, "a")
    _publish(store, "b")
    store.set_alias("studio", "skirt", "production", 1)
    assert store.resolve("studio", "skirt", "production") == 1
    store.set_alias("studio", "skirt", "production", 2)
    assert store.list_aliases("studio", "skirt") == {"production": 2}
    assert store.resolve("studio", "skirt", "1") == 1
    with pytest.raises(VersionNotFound):
        store.set_alias("studio", "skirt", "candidate", 7)
    with pytest.raises(StoreError):
        store.set_alias("studio", "skirt", "12", 1)
    store.delete_alias("studio", "skirt", "production")
    with pytest.raises(AliasNotFound):
        store.resolve("studio", "skirt", "production")
    aliases_dir = store.model_dir("studio", "skirt") / "aliases"
    assert [p.name for p in aliases_dir.iterdir()] == []


def test_tampering_is_detected(tmp_path: Path) -> None:
    store = ModelStore(tmp_path)
    _publish(store, "a")
    info = store.get("studio", "skirt", 1)
    (info.path / "arrays.npz").write_bytes(b"tampered")
    with pytest.raises(IntegrityError, match="arrays.npz"):
        store.verify(info)
    (info.path / "arrays.npz").unlink()
    with pytest.raises(IntegrityError, match="missing"):
        store.verify(info)
    assert json.loads((info.path / "version.json").read_text())["number"] == 1


@pytest.mark.parametrize("bad", ["..", "../x", "a/b", "", ".hidden", "x" * 200])
def test_names_cannot_escape_the_root(tmp_path: Path, bad: str) -> None:
    with pytest.raises(StoreError):
        ModelStore(tmp_path).model_dir("studio", bad)
