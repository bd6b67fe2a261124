"""tus 1.0 over real HTTP, with raw requests and with tuspy (a real tus client)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest
from service_env import (
    TUS,
    ServiceEnv,
    on_s3,
    stored_file,
    stored_keys,
    tus_create,
    tus_patch,
)
from tusclient import client as tus_client
from tusclient.uploader import Uploader


class Sha256Uploader(Uploader):  # type: ignore[misc]
    CHECKSUM_ALGORITHM_PAIR = ("sha256", hashlib.sha256)


def _files(env: ServiceEnv, uid: str) -> list[str]:
    """The keys the storage holds for upload ``uid`` (the folder's, or the bucket's)."""
    return [k for k in stored_keys(env.runtime.settings, "uploads")
            if uid in k.rsplit("/", 1)[1]]


def _names(env: ServiceEnv, uid: str) -> list[str]:
    return [k.rsplit("/", 1)[1] for k in _files(env, uid)]


def test_options_announce_the_protocol(env: ServiceEnv) -> None:
    with env.client() as c:
        r = c.options("/v1/uploads")
    assert r.status_code == 204
    assert r.headers["Tus-Version"] == "1.0.0"
    ext = set(r.headers["Tus-Extension"].split(","))
    assert {"creation", "termination", "checksum", "expiration"} <= ext
    assert r.headers["Tus-Checksum-Algorithm"].split(",")[0] == "sha256"
    assert int(r.headers["Tus-Max-Size"]) == env.runtime.settings.max_upload_bytes


def test_chunks_with_checksums_interruption_and_resume(env: ServiceEnv) -> None:
    key = env.new_studio(f"tus-{env.backend}")
    data = os.urandom(300_000)
    with env.client(key) as c:
        uid = tus_create(c, len(data))
        head = c.head(f"/v1/uploads/{uid}", headers=TUS)
        assert head.headers["Upload-Offset"] == "0"
        assert head.headers["Upload-Length"] == str(len(data))
        assert head.headers["Cache-Control"] == "no-store"
        first = data[:100_000]
        r = tus_patch(c, uid, 0, first, hashlib.sha256(first).digest())
        assert r.status_code == 204, r.text
        assert r.headers["Upload-Offset"] == "100000"
        # A wrong offset is refused with the right one.
        r = tus_patch(c, uid, 0, data[:10])
        assert r.status_code == 409 and r.headers["Upload-Offset"] == "100000"
        assert r.json()["error"] == "conflict"
        # A corrupted chunk is refused with 460 and discarded; what came before is kept.
        second = data[100_000:200_000]
        corrupted = bytes([second[0] ^ 0xFF]) + second[1:]  # never equal to second
        r = tus_patch(c, uid, 100_000, corrupted, hashlib.sha256(second).digest())
        assert r.status_code == 460, r.text
        assert r.json()["error"] == "checksum_mismatch"
        assert c.head(f"/v1/uploads/{uid}", headers=TUS).headers["Upload-Offset"] == "100000"
        # Resume from HEAD's offset.
        r = tus_patch(c, uid, 100_000, second, hashlib.sha256(second).digest())
        assert r.headers["Upload-Offset"] == "200000"
        assert not (env.runtime.settings.uploads_dir / "x").exists()
        info = c.get(f"/v1/uploads/{uid}").json()
        assert info["state"] == "uploading"
        # The finished file does not exist until the last byte is in (the folder holds a
        # .part; S3 a multipart upload, which is no object, and the bytes short of a part).
        if on_s3(env.runtime.settings):
            assert [n.split("-")[0] for n in _names(env, uid)] == [f"{uid}.tail"]
        else:
            assert _names(env, uid) == [f"{uid}.part"]
        r = tus_patch(c, uid, 200_000, data[200_000:])
        assert r.status_code == 204 and r.headers["Upload-Offset"] == str(len(data))
        assert c.get(f"/v1/uploads/{uid}").json()["state"] == "complete"
    files = _files(env, uid)
    assert _names(env, uid) == [uid]
    assert stored_file(env.runtime.settings, files[0]).read_bytes() == data


def test_size_limit_and_bad_headers(env: ServiceEnv) -> None:
    key = env.new_studio(f"tus-limits-{env.backend}")
    limit = env.runtime.settings.max_upload_bytes
    with env.client(key) as c:
        r = c.post("/v1/uploads", headers={**TUS, "Upload-Length": str(limit + 1)})
        assert r.status_code == 413 and r.json()["error"] == "payload_too_large"
        r = c.post("/v1/uploads", headers={"Upload-Length": "10"})
        assert r.status_code == 412 and r.headers["Tus-Version"] == "1.0.0"
        r = c.post("/v1/uploads", headers={**TUS, "Upload-Metadata": "filename !!!"})
        assert r.status_code == 400
        uid = tus_create(c, 10)
        # A chunk running past Upload-Length is refused and nothing of it is kept.
        r = tus_patch(c, uid, 0, b"0123456789ABC")
        assert r.status_code == 413
        assert c.head(f"/v1/uploads/{uid}", headers=TUS).headers["Upload-Offset"] == "0"
        r = c.patch(f"/v1/uploads/{uid}", content=b"x",
                    headers={**TUS, "Upload-Offset": "0", "Content-Type": "text/plain"})
        assert r.status_code == 415
        r = tus_patch(c, uid, 0, b"abc")
        r = c.patch(f"/v1/uploads/{uid}", content=b"x", headers={
            **TUS, "Upload-Offset": "3", "Content-Type": "application/offset+octet-stream",
            "Upload-Checksum": "md5 AAAA"})
        assert r.status_code == 400 and "sha256" in r.json()["detail"]


def test_termination_and_expiry(env: ServiceEnv) -> None:
    from app.db import unit_of_work, utcnow
    from app.models import Upload
    from app.services import uploads

    key = env.new_studio(f"tus-term-{env.backend}")
    with env.client(key) as c:
        uid = tus_create(c, 100)
        assert tus_patch(c, uid, 0, b"a" * 50).status_code == 204
        r = c.delete(f"/v1/uploads/{uid}", headers=TUS)
        assert r.status_code == 204
        assert c.head(f"/v1/uploads/{uid}", headers=TUS).status_code == 404
        assert _files(env, uid) == []
        old = tus_create(c, 100)
        with unit_of_work(env.runtime.session_factory) as s:
            s.get(Upload, old).expires_at = utcnow().replace(year=2000)  # type: ignore[union-attr]
        assert c.head(f"/v1/uploads/{old}", headers=TUS).status_code == 410
        with unit_of_work(env.runtime.session_factory) as s:
            assert uploads.expire_uploads(s, env.runtime.settings) >= 1
        assert c.head(f"/v1/uploads/{old}", headers=TUS).status_code == 404
        assert _files(env, old) == []


def test_tuspy_uploads_in_chunks_and_resumes(env: ServiceEnv, tmp_path: Path) -> None:
    key = env.new_studio(f"tuspy-{env.backend}")
    data = os.urandom(2_500_000)
    src = tmp_path / "seq.zip"
    src.write_bytes(data)
    tus = tus_client.TusClient(f"{env.url}/v1/uploads",
                               headers={"Authorization": f"Bearer {key}"})
    uploader = Sha256Uploader(str(src), client=tus, chunk_size=1_000_000,
                              metadata={"filename": "seq.zip"}, upload_checksum=True)
    uploader.upload_chunk()  # one chunk, then the client "goes away"
    url = uploader.url
    assert url is not None
    uid = url.rsplit("/", 1)[1]
    # A new client resumes from the server's offset.
    again = tus_client.TusClient(f"{env.url}/v1/uploads",
                                 headers={"Authorization": f"Bearer {key}"})
    # tuspy's default checksum is sha1, which tus servers must accept too.
    resumed = again.uploader(str(src), chunk_size=700_000, url=url, upload_checksum=True)
    assert resumed.offset == 1_000_000
    resumed.upload()
    with env.client(key) as c:
        info = c.get(f"/v1/uploads/{uid}").json()
    assert info["state"] == "complete" and info["filename"] == "seq.zip"
    assert [stored_file(env.runtime.settings, k).read_bytes() == data
            for k in _files(env, uid)] == [True]


@pytest.mark.parametrize("path", ["/v1/uploads/nope"])
def test_other_studios_upload_is_404(env: ServiceEnv, path: str) -> None:
    a = env.new_studio(f"tus-a-{env.backend}")
    b = env.new_studio(f"tus-b-{env.backend}")
    with env.client(a) as ca, env.client(b) as cb:
        uid = tus_create(ca, 10)
        for method in ("HEAD", "PATCH", "DELETE", "GET"):
            headers = {**TUS, "Upload-Offset": "0",
                       "Content-Type": "application/offset+octet-stream"}
            r = cb.request(method, f"/v1/uploads/{uid}", headers=headers, content=b"x")
            assert r.status_code == 404, (method, r.status_code)
        assert ca.head(f"/v1/uploads/{uid}", headers=TUS).status_code == 200
        assert cb.get(path).status_code == 404
