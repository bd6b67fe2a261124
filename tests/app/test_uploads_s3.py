"""tus uploads on S3 (moto's server): chunks land as the parts of a multipart upload, short
chunks' bytes as a staged tail; an upload survives the API being killed mid-chunk and resumes
on a new API process; termination and expiry abort the multipart upload."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path
from typing import Any

import httpx
import pytest
from service_env import (
    TUS,
    ApiProcess,
    ServiceEnv,
    patch_then_kill,
    s3_settings,
    service_env,
    tus_create,
    tus_patch,
)

from app.db import unit_of_work, utcnow
from app.models import Upload
from app.services import uploads
from models_store.s3files import PART_SIZE
from tests.s3server import S3Server

pytestmark = pytest.mark.slow

MIB = 1024 * 1024


@pytest.fixture(scope="module")
def s3up(s3_server: S3Server, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[tuple[ServiceEnv, str]]:
    prefix = s3_server.new_prefix()
    with service_env("postgres", tmp_path_factory.mktemp("s3up"),
                     **s3_settings(s3_server, prefix)) as env:
        yield env, prefix


def _offset(c: httpx.Client, uid: str) -> int:
    r = c.head(f"/v1/uploads/{uid}", headers=TUS)
    assert r.status_code == 200, r.text
    return int(r.headers["Upload-Offset"])


def _objects(s3: S3Server, prefix: str) -> dict[str, int]:
    out = s3.client().list_objects_v2(Bucket=s3.bucket, Prefix=prefix + "/")
    return {o["Key"][len(prefix) + 1:]: o["Size"] for o in out.get("Contents", [])}


def _multipart(s3: S3Server, key: str) -> list[dict[str, Any]]:
    out = s3.client().list_multipart_uploads(Bucket=s3.bucket, Prefix=key)
    return list(out.get("Uploads", []))


def _parts(s3: S3Server, key: str) -> list[int]:
    (mp,) = _multipart(s3, key)
    out = s3.client().list_parts(Bucket=s3.bucket, Key=key, UploadId=mp["UploadId"])
    return [p["Size"] for p in out.get("Parts", [])]


def test_upload_resumes_on_a_new_api_after_the_api_is_killed_mid_chunk(
        s3up: tuple[ServiceEnv, str], s3_server: S3Server, tmp_path: Path) -> None:
    env, prefix = s3up
    key = env.new_studio("s3-resume")
    data = os.urandom(2 * PART_SIZE + 3 * MIB)  # two whole parts and a short last one
    auth = {"Authorization": f"Bearer {key}"}
    api = ApiProcess(env.env, tmp_path / "api-1.log").start()
    try:
        with httpx.Client(base_url=api.url, headers=auth, timeout=60) as c:
            uid = tus_create(c, len(data))
            studio = c.get("/v1/me").json()["studio_id"]
            obj = f"{prefix}/uploads/{studio}/{uid}"
            # 3 MiB: shorter than a part, staged as the tail; no part yet
            r = tus_patch(c, uid, 0, data[:3 * MIB], hashlib.sha256(data[:3 * MIB]).digest())
            assert r.status_code == 204 and r.headers["Upload-Offset"] == str(3 * MIB)
            assert _parts(s3_server, obj) == []
            tails = {k: v for k, v in _objects(s3_server, prefix).items() if ".tail-" in k}
            assert list(tails.values()) == [3 * MIB]
            # 6 MiB more: the tail and 5 MiB of it make part 1, 1 MiB is the new tail
            r = tus_patch(c, uid, 3 * MIB, data[3 * MIB:9 * MIB])
            assert r.status_code == 204 and r.headers["Upload-Offset"] == str(9 * MIB)
            assert _parts(s3_server, obj) == [PART_SIZE]
            tails = {k: v for k, v in _objects(s3_server, prefix).items() if ".tail-" in k}
            assert list(tails.values()) == [9 * MIB - PART_SIZE]  # the old tail was deleted

            # the rest, but the API is killed before the chunk's last bytes arrive
            patch_then_kill(c, api, uid, 9 * MIB, data[9 * MIB:18 * MIB], data[18 * MIB:])
    finally:
        api.kill()

    api = ApiProcess(env.env, tmp_path / "api-2.log").start()
    try:
        with httpx.Client(base_url=api.url, headers=auth, timeout=60) as c:
            # nothing of the interrupted chunk was recorded: it resumes at 9 MiB
            assert _offset(c, uid) == 9 * MIB
            rest = data[9 * MIB:]
            # a corrupted chunk (crossing a part boundary) is refused and changes nothing
            bad = bytes([rest[0] ^ 0xFF]) + rest[1:]
            r = tus_patch(c, uid, 9 * MIB, bad, hashlib.sha256(rest).digest())
            assert r.status_code == 460, r.text
            assert _offset(c, uid) == 9 * MIB
            r = tus_patch(c, uid, 9 * MIB, rest, hashlib.sha256(rest).digest())
            assert r.status_code == 204, r.text
            assert r.headers["Upload-Offset"] == str(len(data))
            assert c.get(f"/v1/uploads/{uid}").json()["state"] == "complete"
    finally:
        api.kill()
    got = s3_server.client().get_object(Bucket=s3_server.bucket, Key=obj)["Body"].read()
    assert hashlib.sha256(got).digest() == hashlib.sha256(data).digest()
    assert _multipart(s3_server, obj) == []
    assert not [k for k in _objects(s3_server, prefix) if ".tail-" in k]
    # nothing of it on the API's local disk
    assert not list((env.runtime.settings.data_dir / "uploads").rglob(f"*{uid}*"))


def test_terminated_and_expired_uploads_abort_their_multipart_upload(
        s3up: tuple[ServiceEnv, str], s3_server: S3Server) -> None:
    env, prefix = s3up
    key = env.new_studio("s3-abort")
    with env.client(key) as c:
        studio = c.get("/v1/me").json()["studio_id"]
        ids = []
        for _ in range(2):
            uid = tus_create(c, 20 * MIB)
            r = tus_patch(c, uid, 0, os.urandom(PART_SIZE + MIB))  # a part and a tail
            assert r.status_code == 204, r.text
            obj = f"{prefix}/uploads/{studio}/{uid}"
            assert _parts(s3_server, obj) == [PART_SIZE]
            ids.append(uid)
        terminated, expired = ids
        r = c.delete(f"/v1/uploads/{terminated}", headers=TUS)
        assert r.status_code == 204
        assert c.head(f"/v1/uploads/{terminated}", headers=TUS).status_code == 404
        assert _multipart(s3_server, f"{prefix}/uploads/{studio}/{terminated}") == []

        factory = env.runtime.session_factory
        with unit_of_work(factory) as session:
            row = session.get(Upload, expired)
            assert row is not None
            row.expires_at = utcnow() - timedelta(seconds=1)
        with unit_of_work(factory) as session:
            assert uploads.expire_uploads(session, env.runtime.settings) == 1
        assert c.head(f"/v1/uploads/{expired}", headers=TUS).status_code == 404
    assert _multipart(s3_server, f"{prefix}/uploads/{studio}/{expired}") == []
    left = [k for k in _objects(s3_server, prefix) if k.startswith(f"uploads/{studio}/")]
    assert left == []


def test_small_chunks_and_an_empty_upload(s3up: tuple[ServiceEnv, str],
                                          s3_server: S3Server) -> None:
    """Chunks far below S3's 5 MiB part minimum add up in the tail; an empty upload is an
    empty object at once."""
    env, prefix = s3up
    key = env.new_studio("s3-small")
    data = os.urandom(PART_SIZE + 300_000)
    step = 700_000
    with env.client(key) as c:
        studio = c.get("/v1/me").json()["studio_id"]
        uid = tus_create(c, len(data))
        for off in range(0, len(data), step):
            r = tus_patch(c, uid, off, data[off:off + step])
            assert r.status_code == 204, r.text
        assert c.get(f"/v1/uploads/{uid}").json()["state"] == "complete"
        empty = tus_create(c, 0)
        assert c.get(f"/v1/uploads/{empty}").json()["state"] == "complete"
    objects = _objects(s3_server, prefix)
    assert objects[f"uploads/{studio}/{uid}"] == len(data)
    assert objects[f"uploads/{studio}/{empty}"] == 0
    assert not [k for k in objects if ".tail-" in k]
    got = s3_server.client().get_object(Bucket=s3_server.bucket,
                                        Key=f"{prefix}/uploads/{studio}/{uid}")["Body"].read()
    assert got == data


def test_a_reader_completes_an_upload_whose_api_died_before_completing_it(
        s3up: tuple[ServiceEnv, str], s3_server: S3Server,
        monkeypatch: pytest.MonkeyPatch) -> None:
    from app.repositories.scope import Scope
    from models_store.s3files import S3Files

    env, prefix = s3up
    key = env.new_studio("s3-unfinished")
    data = os.urandom(PART_SIZE + MIB)

    def dies(self: S3Files, key: str, state: dict[str, object]) -> None:
        raise OSError("the process died here")

    with env.client(key) as c:
        uid = tus_create(c, len(data))
        studio = c.get("/v1/me").json()["studio_id"]
        with monkeypatch.context() as m:
            m.setattr(S3Files, "finish", dies)
            r = tus_patch(c, uid, 0, data)
        assert r.status_code == 204, r.text
        assert c.get(f"/v1/uploads/{uid}").json()["state"] == "complete"
    obj = f"{prefix}/uploads/{studio}/{uid}"
    assert f"uploads/{studio}/{uid}" not in _objects(s3_server, prefix)
    assert _parts(s3_server, obj) == [PART_SIZE, MIB]
    with unit_of_work(env.runtime.session_factory) as session:
        uploads.completed_upload(session, Scope(studio), env.runtime.settings, uid)
    got = s3_server.client().get_object(Bucket=s3_server.bucket, Key=obj)["Body"].read()
    assert got == data and _multipart(s3_server, obj) == []
