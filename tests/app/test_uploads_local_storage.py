"""tus on the local folder: chunks are written without an fsync each, the finished file is
fsynced once and renamed; a ``.part`` shorter than the recorded offset (pages the machine lost
in a crash) moves the offset back, so the client resends what was lost; an upload recorded
complete whose rename never happened is finished by its first reader."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest
from service_env import TUS, ServiceEnv

from models_store import files as files_module
from models_store.files import LocalFiles

#: The folder's own behaviour: on the folder even when the suite runs on S3 (conftest.env).
FOLDER_ONLY = True


def test_chunks_are_not_fsynced_the_finished_file_is(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[int] = []
    real_fsync = os.fsync

    def counting_fsync(fd: int) -> None:
        synced.append(os.fstat(fd).st_ino)
        real_fsync(fd)

    monkeypatch.setattr(files_module.os, "fsync", counting_fsync)
    files = LocalFiles(tmp_path)
    key = "uploads/studio/u1"
    data = os.urandom(3 * 100_000)
    state = files.begin(key, len(data))
    part_inode = (tmp_path / "uploads/studio/u1.part").stat().st_ino
    for start in range(0, len(data), 100_000):
        chunk = files.append(key, state, start, len(data))
        chunk.write(data[start:start + 100_000])
        state = chunk.commit(True)
        chunk.close()
    assert synced == []
    files.seal(key, state)
    files.finish(key, state)
    files.finish(key, state)  # idempotent: a reader finishing it again changes nothing
    final = tmp_path / key
    # the data once (the .part renamed keeps its inode), then the folder holding the new name
    assert synced == [part_inode, final.parent.stat().st_ino]
    assert final.stat().st_ino == part_inode and not (tmp_path / f"{key}.part").exists()
    assert hashlib.sha256(final.read_bytes()).digest() == hashlib.sha256(data).digest()


def test_a_part_shorter_than_the_offset_moves_the_offset_back(env: ServiceEnv) -> None:
    key = env.new_studio(f"tus-lost-{env.backend}")
    data = os.urandom(300_000)
    headers = {**TUS, "Content-Type": "application/offset+octet-stream"}
    with env.client(key) as c:
        r = c.post("/v1/uploads", headers={**TUS, "Upload-Length": str(len(data))})
        uid = r.headers["Location"].rsplit("/", 1)[1]
        r = c.patch(f"/v1/uploads/{uid}", content=data[:200_000],
                    headers={**headers, "Upload-Offset": "0"})
        assert r.status_code == 204 and r.headers["Upload-Offset"] == "200000"
        # the machine crashed before the page cache reached the disk: 50 kB of it are lost
        (part,) = env.runtime.settings.uploads_dir.rglob(f"{uid}.part")
        os.truncate(part, 150_000)
        r = c.patch(f"/v1/uploads/{uid}", content=data[200_000:],
                    headers={**headers, "Upload-Offset": "200000"})
        assert r.status_code == 409 and r.headers["Upload-Offset"] == "150000"
        assert c.head(f"/v1/uploads/{uid}", headers=TUS).headers["Upload-Offset"] == "150000"
        r = c.patch(f"/v1/uploads/{uid}", content=data[150_000:],
                    headers={**headers, "Upload-Offset": "150000"})
        assert r.status_code == 204 and r.headers["Upload-Offset"] == str(len(data))
    (final,) = env.runtime.settings.uploads_dir.rglob(uid)
    assert final.read_bytes() == data


def test_a_reader_finishes_an_upload_whose_api_died_before_the_rename(
        env: ServiceEnv, monkeypatch: pytest.MonkeyPatch) -> None:
    from app.db import unit_of_work
    from app.repositories.scope import Scope
    from app.services import uploads

    key = env.new_studio(f"tus-unfinished-{env.backend}")
    data = os.urandom(100_000)

    def dies(self: LocalFiles, key: str, state: dict[str, object]) -> None:
        raise OSError("the process died here")

    with env.client(key) as c:
        r = c.post("/v1/uploads", headers={**TUS, "Upload-Length": str(len(data))})
        uid = r.headers["Location"].rsplit("/", 1)[1]
        studio = c.get("/v1/me").json()["studio_id"]
        with monkeypatch.context() as m:
            m.setattr(LocalFiles, "finish", dies)
            r = c.patch(f"/v1/uploads/{uid}", content=data, headers={
                **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"})
        assert r.status_code == 204, r.text
        assert c.get(f"/v1/uploads/{uid}").json()["state"] == "complete"
    folder = env.runtime.settings.uploads_dir / studio
    assert (folder / f"{uid}.part").is_file() and not (folder / uid).exists()
    with unit_of_work(env.runtime.session_factory) as session:
        got = uploads.completed_upload(session, Scope(studio), env.runtime.settings, uid)
    assert got == f"uploads/{studio}/{uid}"
    assert (folder / uid).read_bytes() == data and not (folder / f"{uid}.part").exists()


def test_acknowledged_patches_survive_the_api_killed_mid_chunk(env: ServiceEnv,
                                                               tmp_path: Path) -> None:
    # No fsync per chunk: what a PATCH acknowledged is in the page cache, which outlives the
    # API process. SIGKILL the API while a chunk streams; a new API resumes at the last
    # acknowledged offset and the finished file is the data, byte for byte.
    import httpx
    from service_env import ApiProcess, patch_then_kill, tus_patch

    key = env.new_studio(f"tus-killed-{env.backend}")
    mib = 1024 * 1024
    data = os.urandom(13 * mib)
    auth = {"Authorization": f"Bearer {key}"}
    api = ApiProcess(env.env, tmp_path / "api-1.log").start()
    try:
        with httpx.Client(base_url=api.url, headers=auth, timeout=60) as c:
            r = c.post("/v1/uploads", headers={**TUS, "Upload-Length": str(len(data))})
            uid = r.headers["Location"].rsplit("/", 1)[1]
            r = tus_patch(c, uid, 0, data[:5 * mib])  # more than one 4 MiB write block
            assert r.status_code == 204 and r.headers["Upload-Offset"] == str(5 * mib)
            patch_then_kill(c, api, uid, 5 * mib, data[5 * mib:10 * mib], data[10 * mib:])
    finally:
        api.kill()
    api = ApiProcess(env.env, tmp_path / "api-2.log").start()
    try:
        with httpx.Client(base_url=api.url, headers=auth, timeout=60) as c:
            r = c.head(f"/v1/uploads/{uid}", headers=TUS)
            assert r.headers["Upload-Offset"] == str(5 * mib)  # the interrupted chunk: dropped
            r = tus_patch(c, uid, 5 * mib, data[5 * mib:])
            assert r.status_code == 204 and r.headers["Upload-Offset"] == str(len(data))
            studio = c.get("/v1/me").json()["studio_id"]
    finally:
        api.kill()
    final = env.runtime.settings.uploads_dir / studio / uid
    assert hashlib.sha256(final.read_bytes()).digest() == hashlib.sha256(data).digest()
