"""The file storage on S3 (moto's server) by itself: whole objects and their local copies, a
chunk racing another with different bytes is caught at completion, and the model store's
bucket sweep leaves the file areas alone."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from models_store.files import UploadCorrupted
from models_store.s3 import S3Storage
from models_store.s3files import PART_SIZE, S3Files, part_size_for
from tests.s3server import CREDENTIALS, S3Server

pytestmark = pytest.mark.slow
MIB = 1024 * 1024


def _files(s3: S3Server, tmp: Path, prefix: str) -> S3Files:
    return S3Files.connect(s3.bucket, cache_dir=tmp / "cache", prefix=prefix,
                           endpoint_url=s3.endpoint_url, region=CREDENTIALS["region_name"],
                           access_key_id=CREDENTIALS["aws_access_key_id"],
                           secret_access_key=CREDENTIALS["aws_secret_access_key"])


def test_whole_objects_and_their_local_copies(s3_server: S3Server, tmp_path: Path) -> None:
    files = _files(s3_server, tmp_path, s3_server.new_prefix())
    data = os.urandom(3 * MIB)
    with files.tmp_dir() as tmp:
        (tmp / "a.npz").write_bytes(data)
        files.put("results/s/r/clothing.npz", tmp / "a.npz")
        assert not (tmp / "a.npz").exists()  # consumed: it became the cached copy
    assert files.size("results/s/r/clothing.npz") == len(data)
    assert files.read_bytes("results/s/r/clothing.npz") == data
    blocks, size = files.stream("results/s/r/clothing.npz")
    assert size == len(data) and b"".join(blocks) == data
    # another host: an empty cache fetches its copy once
    other = _files(s3_server, tmp_path / "other", files.prefix)
    copy = other.local("results/s/r/clothing.npz")
    assert copy == tmp_path / "other/cache/results/s/r/clothing.npz"
    assert copy.read_bytes() == data
    other.materialize("results/s/r/clothing.npz", tmp_path / "linked.npz")
    assert (tmp_path / "linked.npz").read_bytes() == data
    for missing in (other.local, other.size, other.read_bytes, other.stream):
        with pytest.raises(FileNotFoundError):
            missing("results/s/r/none.npz")  # type: ignore[operator]
    files.delete("results/s/r/clothing.npz")
    assert not files.exists("results/s/r/clothing.npz")


def test_part_size_stays_within_ten_thousand_parts() -> None:
    assert part_size_for(0) == part_size_for(PART_SIZE * 10_000) == PART_SIZE
    big = 200 * 1024**3
    assert part_size_for(big) % MIB == 0 and -(-big // part_size_for(big)) <= 10_000


def test_a_racing_chunk_with_other_bytes_fails_the_completion(s3_server: S3Server,
                                                              tmp_path: Path) -> None:
    files = _files(s3_server, tmp_path, s3_server.new_prefix())
    key, length = "uploads/s/u", PART_SIZE + MIB
    state = files.begin(key, length)
    first, second = files.append(key, state, 0, length), files.append(key, state, 0, length)
    first.write(os.urandom(length))
    recorded = first.commit(True)  # the offset's compare-and-set records this one
    first.close()
    second.write(os.urandom(PART_SIZE))  # overwrites part 1 with other bytes
    second.close()
    with pytest.raises(UploadCorrupted):
        files.finish(key, recorded)
    files.abort(key, recorded)
    assert s3_server.client().list_multipart_uploads(
        Bucket=s3_server.bucket, Prefix=files._key(key)).get("Uploads", []) == []


def test_the_store_sweep_leaves_the_file_areas_alone(s3_server: S3Server,
                                                     tmp_path: Path) -> None:
    prefix = s3_server.new_prefix()
    files = _files(s3_server, tmp_path, prefix)
    store = S3Storage(files.client, s3_server.bucket, prefix=prefix, cache_dir=tmp_path / "m")
    c = s3_server.client()
    kept = ["uploads/s/u", "uploads/s/u2.tail-x", "sequences/s/d/q.npz",
            "results/s/r/clothing.npz"]
    for k in kept:
        c.put_object(Bucket=s3_server.bucket, Key=f"{prefix}/{k}", Body=b"x")
    orphan = f"{prefix}/s/skirt/objects/job1-abc-1234/pca.npz"  # no manifest names it
    c.put_object(Bucket=s3_server.bucket, Key=orphan, Body=b"x")
    assert store.clean_staging(older_than_seconds=0.0, key=None) == 1
    left = {o["Key"][len(prefix) + 1:] for o in c.list_objects_v2(
        Bucket=s3_server.bucket, Prefix=prefix + "/").get("Contents", [])}
    assert left == set(kept)
