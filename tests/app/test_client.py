"""clothlayer.client and ``clothlayer remote`` against a live server (PostgreSQL, Redis, uvicorn
over HTTP and a real Celery worker): an upload interrupted after its second chunk resumes from
the server's offset in a new client (as a new process would) and ingests, and so does a CLI
upload killed with SIGKILL; a stale state entry restarts, a stalled chunk times out; folders go
up as zips (OBJ frames, a bundle); training, synthesis (answered at once and through a job) and
downloads; the API's errors and failed, cancelled and unfinished jobs as typed errors; the CLI
verbs end to end in subprocesses."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import threading
import zipfile
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import httpx
import pytest
from service_env import ROOT, ServiceEnv, free_port, service_env, wait_until

from clothlayer.client import (
    Client,
    ClothlayerClientError,
    ClothlayerConnectionError,
    JobCancelledError,
    JobFailedError,
    JobTimeoutError,
    NotFoundError,
    ServerError,
    UnauthorizedError,
    ValidationFailedError,
)
from clothlayer.client.errors import api_error
from clothlayer.client.upload import zip_folder
from tests.imports import modules_loaded

pytestmark = pytest.mark.slow

TOPOLOGY = "notoes_collapse10pc"
#: Less than test_flow's training (8 components, 150 iterations): no model is under test here.
CONFIG = {"n_components": 4, "max_iterations": 30}
#: Walks of more frames than this are answered with a job (the client then waits for it).
SYNC_MAX_FRAMES = 20


class Dropped(Exception):
    """The connection 'drops' (raised from the chunk callback)."""


@pytest.fixture(scope="module")
def cenv(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceEnv]:
    with service_env("postgres", tmp_path_factory.mktemp("client"),
                     sync_max_frames=SYNC_MAX_FRAMES) as env:
        env.start_worker()
        yield env


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two short generated walks: an OBJ zip, a folder of OBJ frames, their bodies, and both
    as a bundle folder."""
    from clothlayer import formats
    from clothlayer.synthetic import generate_dataset

    root = tmp_path_factory.mktemp("client-data")
    ds = generate_dataset(n_sequences=2, n_frames=24, topology=TOPOLOGY, garment="skirt", seed=0)
    first, second = ds.sequences
    formats.write_sequence(root / "walk_00.zip", first.clothing)
    formats.write_body(root / "walk_00_body.npz", first.body)
    formats.write_sequence(root / "frames.zip", second.clothing)
    with zipfile.ZipFile(root / "frames.zip") as zf:
        zf.extractall(root / "walk_01")  # frame_0000.obj ...
    formats.write_body(root / "walk_01_body.npz", second.body)
    formats.write_bundle(root / "bundle", ds)
    return {"zip": root / "walk_00.zip", "zip_body": root / "walk_00_body.npz",
            "frames": root / "walk_01", "frames_body": root / "walk_01_body.npz",
            "bundle": root / "bundle"}


def _server_file(env: ServiceEnv, key: str, upload_id: str) -> Path:
    """A local path holding the finished upload's stored bytes (on S3, a copy)."""
    from app.files import files_for

    with env.client(key) as c:
        studio = c.get("/v1/me").json()["studio_id"]
    return files_for(env.runtime.settings).local(f"uploads/{studio}/{upload_id}")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_interrupted_upload_resumes_from_the_server_offset(cenv: ServiceEnv,
                                                           data: dict[str, Path],
                                                           tmp_path: Path) -> None:
    key = cenv.new_studio("resume")
    state = tmp_path / "uploads.json"
    source = data["zip"]
    size = source.stat().st_size
    chunk = size // 5 + 1  # five PATCHes
    seen: list[int] = []

    def drop_after_the_second_chunk(offset: int, total: int) -> None:
        seen.append(offset)
        if len(seen) == 3:  # the start, then two chunks
            raise Dropped

    with Client(cenv.url, key, state_file=state, progress=False) as c, pytest.raises(Dropped):
        c.upload(source, chunk_size=chunk, on_chunk=drop_after_the_second_chunk)
    assert seen == [0, chunk, 2 * chunk]
    entries = json.loads(state.read_text())
    assert len(entries) == 1 and key not in state.read_text()  # the key is never written
    (entry,) = entries.values()
    upload_id = entry["url"].rsplit("/", 1)[1]
    assert entry["filename"] == "walk_00.zip" and entry["size"] == size
    with cenv.client(key) as raw:
        head = raw.head(f"/v1/uploads/{upload_id}", headers={"Tus-Resumable": "1.0.0"})
    assert head.headers["Upload-Offset"] == str(2 * chunk)

    # a new client, as a new process after a crash: the state file alone says where it was
    offsets: list[int] = []
    with Client(cenv.url, key, state_file=state, progress=False) as c:
        done = c.upload_file(source, chunk_size=chunk,
                             on_chunk=lambda offset, total: offsets.append(offset))
        assert (done.id, done.resumed_from, done.size) == (upload_id, 2 * chunk, size)
        assert offsets == [2 * chunk, 3 * chunk, 4 * chunk, size]  # the rest only
        assert json.loads(state.read_text()) == {}  # finished: forgotten
        info = c.get_upload(upload_id)
        assert (info["state"], info["offset"], info["filename"]) == ("complete", size,
                                                                     "walk_00.zip")
        assert _sha256(_server_file(cenv, key, upload_id)) == _sha256(source)

        body = c.upload(data["zip_body"])
        ds = c.create_dataset("resumed")
        answer = c.add_sequences(ds["id"], [{"name": "walk_00", "clothing_upload_id": done.id,
                                             "body_upload_id": body, "fps": 30, "units": "m",
                                             "up_axis": "z"}])
    assert answer["job"]["state"] == "succeeded"
    assert [s["name"] for s in answer["dataset"]["sequences"]] == ["walk_00"]


def test_a_stale_upload_url_in_the_state_file_starts_a_new_upload(
        cenv: ServiceEnv, data: dict[str, Path], tmp_path: Path) -> None:
    """An upload the server no longer has (deleted, expired, another studio's) restarts."""
    key = cenv.new_studio("stale")
    state = tmp_path / "uploads.json"
    source = data["zip_body"]
    with Client(cenv.url, key, state_file=state, progress=False) as c:
        with pytest.raises(Dropped):
            c.upload(source, chunk_size=source.stat().st_size // 3 + 1,
                     on_chunk=lambda offset, total: _raise_if(offset > 0))
        (entry,) = json.loads(state.read_text()).values()
        c.request("DELETE", entry["url"], headers={"Tus-Resumable": "1.0.0"})
        done = c.upload_file(source)
    assert done.resumed_from == 0 and done.id != entry["url"].rsplit("/", 1)[1]
    assert _sha256(_server_file(cenv, key, done.id)) == _sha256(source)


def test_an_upload_deleted_midway_fails_at_once_as_not_found(
        cenv: ServiceEnv, data: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    """A refusal is not retried: the refused PATCH is the last request (tuspy would retry
    twice, a second apart, asking the offset with a HEAD each time)."""
    key = cenv.new_studio("deleted")
    source = data["zip_body"]
    chunk = source.stat().st_size // 3 + 1
    sent = _record_requests(monkeypatch)
    deleted: list[str] = []
    with Client(cenv.url, key, state_file=False, progress=False,
                transport=_Recorded(sent)) as c:
        def delete_after_the_first_chunk(offset: int, total: int) -> None:
            if offset > 0:
                (upload,) = [u for u in _uploads(cenv, key) if u["state"] == "uploading"]
                deleted.append(upload["id"])
                c.request("DELETE", f"/v1/uploads/{upload['id']}",
                          headers={"Tus-Resumable": "1.0.0"})

        with pytest.raises(NotFoundError) as gone:
            c.upload(source, chunk_size=chunk, on_chunk=delete_after_the_first_chunk)
    assert gone.value.status == 404 and "PATCH" in str(gone.value)
    url = f"{cenv.url}/v1/uploads/{deleted[0]}"
    assert [(method, offset) for method, to, offset in sent if to == url] == [
        ("HEAD", None), ("PATCH", "0"), ("DELETE", None), ("PATCH", str(chunk))]


#: A request the client sent: method, URL and ``Upload-Offset`` (None without one).
Sent = tuple[str, str, str | None]


class _Recorded(httpx.BaseTransport):
    """The client's transport, noting every request it sends (creation, HEAD, DELETE...)."""

    def __init__(self, sent: list[Sent]) -> None:
        self.sent = sent
        self.inner = httpx.HTTPTransport()

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        self.sent.append((request.method, str(request.url), request.headers.get("upload-offset")))
        return self.inner.handle_request(request)

    def close(self) -> None:
        self.inner.close()


def _record_requests(monkeypatch: pytest.MonkeyPatch) -> list[Sent]:
    """A list that gets every chunk the client sends with ``requests`` (tuspy's PATCHes do not
    go through the client's transport); pass it to :class:`_Recorded` for the rest."""
    import requests

    sent: list[Sent] = []
    patch = requests.patch

    def recorded(url: str, *args: Any, **kwargs: Any) -> Any:
        headers = {k.lower(): v for k, v in (kwargs.get("headers") or {}).items()}
        sent.append(("PATCH", url, headers.get("upload-offset")))
        return patch(url, *args, **kwargs)

    monkeypatch.setattr(requests, "patch", recorded)
    return sent


def _uploads(env: ServiceEnv, key: str) -> list[dict[str, Any]]:
    """The studio's uploads, from the database (the API has no list of them)."""
    from sqlalchemy import select

    from app.db import unit_of_work
    from app.models import Upload

    with env.client(key) as c:
        studio = c.get("/v1/me").json()["studio_id"]
    with unit_of_work(env.runtime.session_factory) as s:
        rows = s.scalars(select(Upload).where(Upload.studio_id == studio)).all()
        return [{"id": u.id, "state": u.state} for u in rows]


def _raise_if(condition: bool) -> None:
    if condition:
        raise Dropped


class _StallingTus(BaseHTTPRequestHandler):
    """A tus server (one upload) that takes the first chunk, then reads the next ones and never
    answers them (a stalled link) until ``server.release`` is set; after that it takes them."""

    server: _StallingServer

    def do_POST(self) -> None:
        self.send_response(201)
        self.send_header("Location", "/v1/uploads/stalled")
        self.send_header("Content-Length", "0")
        self.end_headers()

    def do_HEAD(self) -> None:
        self.send_response(200)
        self.send_header("Upload-Offset", str(len(self.server.received)))
        self.send_header("Upload-Length", str(self.server.size))
        self.end_headers()

    def do_PATCH(self) -> None:
        chunk = self.rfile.read(int(self.headers["Content-Length"]))
        offset = int(self.headers["Upload-Offset"])
        with self.server.lock:
            self.server.patches.append(offset)
        if offset > 0 and not self.server.release.is_set():
            self.server.release.wait(30)  # the client's timeout ends the wait, not this
            return  # the connection closes unanswered
        if offset != len(self.server.received):
            self.send_response(409)
        else:
            self.server.received += chunk
            self.send_response(204)
            self.send_header("Upload-Offset", str(len(self.server.received)))
        self.send_header("Content-Length", "0")
        self.end_headers()

    def log_message(self, *args: Any) -> None:
        pass


class _StallingServer(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, size: int) -> None:
        super().__init__(("127.0.0.1", 0), _StallingTus)
        self.size = size
        self.received = b""
        self.patches: list[int] = []  # the Upload-Offset of every PATCH
        self.lock = threading.Lock()
        self.release = threading.Event()


def test_a_stalled_chunk_times_out_and_stays_resumable(data: dict[str, Path],
                                                       tmp_path: Path) -> None:
    """tuspy sends chunks without a timeout; the client's own applies to them too."""
    source = data["zip_body"]
    size = source.stat().st_size
    chunk = size // 2 + 1
    server = _StallingServer(size)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    url = f"http://127.0.0.1:{server.server_port}"
    state = tmp_path / "uploads.json"
    try:
        with (Client(url, "cl_x", timeout=1.0, state_file=state, progress=False) as c,
              pytest.raises(ClothlayerConnectionError, match="interrupted") as stalled):
            c.upload(source, chunk_size=chunk)
        # the client's read timeout ended each attempt (the server never answers nor closes
        # the connection before its release; without the timeout this would wait that out)
        assert "Read timed out" in str(stalled.value), stalled.value
        assert "upload the same file again to resume" in str(stalled.value)
        assert server.patches == [0, chunk, chunk, chunk]  # tuspy's two retries
        assert [e["url"] for e in json.loads(state.read_text()).values()] == [
            f"{url}/v1/uploads/stalled"]

        server.release.set()
        with Client(url, "cl_x", state_file=state, progress=False) as c:
            done = c.upload_file(source, chunk_size=chunk)
        assert (done.id, done.resumed_from, done.size) == ("stalled", chunk, size)
        assert server.received == source.read_bytes()
        assert json.loads(state.read_text()) == {}
    finally:
        server.release.set()
        server.shutdown()
        server.server_close()


def test_upload_folders_train_synthesize_download(cenv: ServiceEnv, data: dict[str, Path],
                                                  tmp_path: Path) -> None:
    from clothlayer import formats

    key = cenv.new_studio("client")
    with Client(cenv.url, key, state_file=tmp_path / "uploads.json", progress=True) as c:
        # a folder of OBJ frames goes up as <folder>.zip: a sequence, by its suffix
        frames = c.upload(data["frames"], chunk_size=256 * 1024)
        assert c.get_upload(frames)["filename"] == "walk_01.zip"
        body = c.upload(data["frames_body"])
        ds = c.create_dataset("frames", description="an OBJ frame folder")
        answer = c.add_sequences(ds["id"], [{"name": "walk_01", "clothing_upload_id": frames,
                                             "body_upload_id": body, "fps": 30}])
        assert answer["dataset"]["sequences"][0]["n_frames"] == 24

        # a bundle folder (dataset.json at its root) likewise, then ingested whole
        bundle = c.upload(data["bundle"])
        ds = c.create_dataset("bundle")
        answer = c.add_bundle(ds["id"], bundle)
        assert [s["state"] for s in answer["dataset"]["sequences"]] == ["valid", "valid"]

        version = c.train("skirt", ds["id"], CONFIG)
        assert version["number"] == 1
        assert version["manifest"]["config"]["n_components"] == CONFIG["n_components"]
        assert version["manifest"]["dataset_hash"] == answer["dataset"]["content_hash"]

        # answered at once, then (longer than SYNC_MAX_FRAMES) through a job the client waits on
        quick = c.synthesize("skirt", 1, {"walk": {"frames": 12, "speed": 1.2}},
                             shape={"height": 0.7})
        assert quick["n_frames"] == 12 and quick["quality"]["verdict"] in ("ok", "warning",
                                                                           "poor")
        c.set_alias("skirt", "production", 1)
        slow = c.synthesize("skirt", "production", {"walk": {"frames": SYNC_MAX_FRAMES + 5}})
        assert slow["n_frames"] == SYNC_MAX_FRAMES + 5 and slow["id"] != quick["id"]

        npz = c.download(quick["id"], "npz", tmp_path / "out" / "walk.npz")
        assert npz == tmp_path / "out" / "walk.npz"
        clothing = formats.read_mesh_sequence(npz)
        assert clothing.n_frames == 12 and clothing.n_vertices == quick["n_vertices"]
        glb = c.download(slow["id"], "glb", tmp_path / "out")  # a folder: the server's name
        assert glb.parent == tmp_path / "out" and glb.suffix == ".glb"
        assert glb.read_bytes()[:4] == b"glTF"
        assert glb.stat().st_mode & 0o777 == 0o666 & ~_umask()  # not the temporary's 0600
        assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
            [glb.name, "walk.npz"])  # no temporary file left behind

        # a training job that fails: the typed error carries the job's error
        with pytest.raises(JobFailedError) as failed:
            c.train("skirt", ds["id"], {**CONFIG, "reference_sequence": "no-such-walk"})
        assert failed.value.state == "failed" and failed.value.job["kind"] == "train"
        assert failed.value.error and "no-such-walk" in str(failed.value)


def test_api_errors_and_job_outcomes_are_typed(cenv: ServiceEnv, tmp_path: Path) -> None:
    key = cenv.new_studio("errors")
    with Client(cenv.url, key, state_file=False, progress=False) as c:
        with pytest.raises(NotFoundError) as missing:
            c.synthesize("no-such-model", 1, {"walk": {"frames": 5}})
        assert (missing.value.status, missing.value.error) == (404, "not_found")
        assert "no-such-model" in str(missing.value.detail)
        assert "404 not_found" in str(missing.value) and "/synthesize" in str(missing.value)

        with pytest.raises(ValidationFailedError) as invalid:
            c.synthesize("no-such-model", 1, {"walk": {"frames": 5, "speed": 5.0}})
        assert (invalid.value.status, invalid.value.error) == (422, "validation_error")
        assert ["body", "motion", "walk", "speed"] in [d["loc"] for d in invalid.value.detail]
        assert "body.motion.walk.speed" in str(invalid.value)

        with pytest.raises(ClothlayerClientError, match="unknown download format 'obj'"):
            c.download("any", "obj")

        job = c.request("POST", "/v1/jobs", json={"kind": "sleep",
                                                  "params": {"seconds": 30}}).json()
        with pytest.raises(JobTimeoutError) as late:
            c.wait_job(job["id"], timeout=0.3, poll=0.1)
        assert late.value.job_id == job["id"] and "goes on running" in str(late.value)
        c.cancel_job(job["id"])
        with pytest.raises(JobCancelledError) as cancelled:
            c.wait_job(job["id"], timeout=30, poll=0.1)
        assert cancelled.value.state == "cancelled"

    with Client(cenv.url, "cl_not-a-key", state_file=False, progress=False) as c:
        with pytest.raises(UnauthorizedError) as denied:
            c.me()
        assert denied.value.status == 401 and denied.value.error == "unauthorized"
        with pytest.raises(UnauthorizedError):  # the tus creation, through tuspy
            c.upload(Path(__file__))

    with (Client(f"http://127.0.0.1:{free_port()}", key, state_file=False) as c,
          pytest.raises(ClothlayerConnectionError, match="GET http://127.0.0.1")):
        c.me()
    proxy = api_error(502, b"<html>Bad Gateway</html>", method="GET", url="/v1/me")
    assert isinstance(proxy, ServerError) and proxy.error == "http_502"
    assert "<html>Bad Gateway</html>" in str(proxy)


def test_a_folder_zips_to_the_same_bytes_every_time(data: dict[str, Path],
                                                    tmp_path: Path) -> None:
    """What lets a folder's upload resume: the zip rebuilt after a crash is the same file."""
    assert zip_folder(data["bundle"], tmp_path / "a.zip") == 5  # dataset.json + 2 x 2 npz
    os.utime(data["bundle"] / "dataset.json", (0, 0))
    zip_folder(data["bundle"], tmp_path / "b.zip")
    assert _sha256(tmp_path / "a.zip") == _sha256(tmp_path / "b.zip")
    with zipfile.ZipFile(tmp_path / "a.zip") as zf:
        assert "dataset.json" in zf.namelist()
    (tmp_path / "empty").mkdir()
    with pytest.raises(ClothlayerClientError, match="holds no files"):
        zip_folder(tmp_path / "empty", tmp_path / "c.zip")


def _remote_env(env: ServiceEnv, cache: Path, key: str | None) -> dict[str, str]:
    environ = {k: v for k, v in os.environ.items() if not k.startswith("CLOTHLAYER_")}
    environ.update(PYTHONPATH=str(ROOT), CLOTHLAYER_URL=env.url, CLOTHLAYER_CACHE_DIR=str(cache))
    if key is not None:
        environ["CLOTHLAYER_KEY"] = key
    return environ


def _remote(env: ServiceEnv, cache: Path, *args: str, key: str | None = None
            ) -> subprocess.CompletedProcess[str]:
    """``clothlayer remote ...`` in a new process (URL and key from the environment)."""
    return subprocess.run([sys.executable, "-m", "clothlayer.cli", "remote", *args],
                          cwd=ROOT, env=_remote_env(env, cache, key), capture_output=True,
                          text=True, timeout=300)


def _json_out(out: subprocess.CompletedProcess[str]) -> Any:
    assert out.returncode == 0, out.stdout + out.stderr
    return json.loads(out.stdout)


def test_cli_verbs_end_to_end(cenv: ServiceEnv, data: dict[str, Path], tmp_path: Path) -> None:
    key = cenv.new_studio("cli")
    cache = tmp_path / "cache"
    up = _json_out(_remote(cenv, cache, "upload", str(data["bundle"]), "--dataset",
                           "cli-skirts", "--quiet", key=key))
    assert up["filename"] == "bundle.zip" and up["resumed_from"] == 0
    assert up["dataset"]["name"] == "cli-skirts" and len(up["dataset"]["sequences"]) == 2

    config = tmp_path / "config.json"
    config.write_text(json.dumps({"max_iterations": CONFIG["max_iterations"]}))
    trained = _json_out(_remote(
        cenv, cache, "train", "cli-skirt", "--dataset", up["dataset"]["id"], "--config",
        str(config), "--components", str(CONFIG["n_components"]), "--alias", "production",
        "--key", key))  # the key as an option this time
    assert trained["version"] == 1 and trained["aliases"] == ["production"]
    assert "E_train_mm" in trained["metrics"]

    out = tmp_path / "out"
    synth = _json_out(_remote(cenv, cache, "synthesize", "cli-skirt", "--version",
                              "production", "--walk", "speed=1.2", "--frames", "10",
                              "--shape", "height=0.7", "--out", str(out / "walk.glb"),
                              "--quiet", key=key))
    assert synth["frames"] == 10 and synth["version"] == 1
    assert (out / "walk.glb").read_bytes()[:4] == b"glTF"

    down = _json_out(_remote(cenv, cache, "download", synth["result"], "--out",
                             str(out / "walk.usdc"), key=key))
    assert Path(down["out"]).read_bytes()[:8] == b"PXR-USDC"

    refused = _remote(cenv, cache, "synthesize", "no-such-model", "--quiet", key=key)
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert "404 not_found" in refused.stderr and "no-such-model" in refused.stderr
    keyless = _remote(cenv, cache, "download", synth["result"], "--format", "npz")
    assert keyless.returncode == 2 and "CLOTHLAYER_KEY" in keyless.stderr
    assert not (cache / "uploads.json").exists() or json.loads(
        (cache / "uploads.json").read_text()) == {}


def test_a_killed_cli_upload_resumes_when_run_again(cenv: ServiceEnv, data: dict[str, Path],
                                                    tmp_path: Path) -> None:
    """SIGKILL mid-upload (5 KiB chunks: about 170 PATCHes), then the same command again: it
    zips the folder to the same bytes, finds the upload in the state file and sends the rest."""
    key = cenv.new_studio("killed")
    cache = tmp_path / "cache"
    zip_folder(data["bundle"], tmp_path / "bundle.zip")
    size = (tmp_path / "bundle.zip").stat().st_size
    proc = subprocess.Popen(
        [sys.executable, "-m", "clothlayer.cli", "remote", "upload", str(data["bundle"]),
         "--chunk-size", str(5 / 1024), "--quiet"], cwd=ROOT, env=_remote_env(cenv, cache, key),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with cenv.client(key) as raw:
            def part_sent() -> int | None:
                assert proc.poll() is None, "the upload finished before it could be killed"
                try:
                    entries = json.loads((cache / "uploads.json").read_text())
                except FileNotFoundError:
                    return None
                if not entries:
                    return None
                (entry,) = entries.values()
                head = raw.head(entry["url"], headers={"Tus-Resumable": "1.0.0"})
                return int(head.headers["Upload-Offset"]) or None

            sent = wait_until(part_sent, 60, 0.02, message="the first chunks to arrive")
            proc.kill()
            proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    again = _json_out(_remote(cenv, cache, "upload", str(data["bundle"]), "--dataset",
                              "killed", "--quiet", key=key))
    assert sent <= again["resumed_from"] < size, (sent, again, size)
    assert _sha256(_server_file(cenv, key, again["upload_id"])) == _sha256(
        tmp_path / "bundle.zip")
    assert len(again["dataset"]["sequences"]) == 2


def test_the_client_imports_no_service_code_and_the_core_no_client() -> None:
    code = ("import clothlayer.client, clothlayer.cli_remote, clothlayer.cli;"
            "import clothlayer.cli as cli; cli.build_parser()")
    assert modules_loaded(code, ("fastapi", "sqlalchemy", "celery", "app", "workers",
                                 "torch")) == []
    code = "import clothlayer, clothlayer.cli; clothlayer.cli.build_parser()"
    assert modules_loaded(code, ("httpx", "tusclient", "requests")) == []


def test_http_base_url_is_required() -> None:
    with pytest.raises(ClothlayerClientError, match="must start with http"):
        Client("127.0.0.1:8000", "cl_x")
    with pytest.raises(ClothlayerClientError, match="API key is required"):
        Client("http://127.0.0.1:8000", "")
