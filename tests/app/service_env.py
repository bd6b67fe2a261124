"""A real service for tests: a database (PostgreSQL or SQLite), a broker (Redis or kombu's SQLite
transport), the API over HTTP (uvicorn on a free port) and real Celery worker processes."""

from __future__ import annotations

import base64
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import uvicorn
from sqlalchemy import create_engine, text

from app.db import unit_of_work
from app.migrate import upgrade
from app.runtime import Runtime
from app.services import auth
from app.settings import Settings
from workers.celery_app import prepare_broker

ROOT = Path(__file__).resolve().parents[2]
POSTGRES_URL = os.environ.get(
    "CLOTHLAYER_TEST_POSTGRES_URL", "postgresql+psycopg2://root@127.0.0.1:5432/test"
)
REDIS_URL = os.environ.get("CLOTHLAYER_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
CORE_CACHE = Path.home() / ".cache" / "clothlayer"
#: ``s3`` runs every service of the suite on S3 (moto's server, one per test process, each
#: service under its own prefix) instead of the local folder; ``local`` (the default) leaves
#: the storage to each test. The suite runs on the folder in CI, but for the modules that add
#: ``ALSO_ON_S3`` (below) and the S3-specific tests (test_*s3*.py);
#: ``CLOTHLAYER_TEST_STORAGE=s3`` checks all the rest.
TEST_STORAGE = os.environ.get("CLOTHLAYER_TEST_STORAGE", "local")
if TEST_STORAGE not in ("local", "s3"):
    raise ValueError(f"CLOTHLAYER_TEST_STORAGE must be local or s3, not {TEST_STORAGE!r}")
#: The backend a module adds to its fixture's ``postgres`` and ``sqlite`` to run on S3 in the
#: suite's own pass too (the README's test command, CI): ``postgres+s3`` is PostgreSQL with its
#: files and store on the test process's moto server. Under ``CLOTHLAYER_TEST_STORAGE=s3``
#: every service is on S3 already, so it is not added. test_flow.py uses it: its upload,
#: ingest, training, alias, synthesis, every download format and worker killed mid-training
#: go through every storage path; the S3 tests (test_*s3*.py) cover the rest.
ALSO_ON_S3: list[str] = ["postgres+s3"] if TEST_STORAGE == "local" else []

#: Short leases and intervals so that death, loss and re-delivery happen within seconds.
FAST_JOB_SETTINGS: dict[str, Any] = {
    "environment": "test",
    "job_lease_seconds": 3.0,
    "job_heartbeat_seconds": 0.5,
    "job_requeue_after_seconds": 3.0,
    "reaper_interval_seconds": 0.5,
    "broker_visibility_timeout": 4,
    "sync_wait_seconds": 60.0,
    "log_json": True,
    "log_level": "INFO",
}


#: The tus protocol header of every upload request.
TUS = {"Tus-Resumable": "1.0.0"}


def tus_patch(c: httpx.Client, uid: str, offset: int, data: Any,
              checksum: bytes | None = None) -> httpx.Response:
    """One tus PATCH of ``data`` at ``offset`` (with its sha256 ``Upload-Checksum`` if given)."""
    headers = {**TUS, "Upload-Offset": str(offset),
               "Content-Type": "application/offset+octet-stream"}
    if checksum is not None:
        headers["Upload-Checksum"] = "sha256 " + base64.b64encode(checksum).decode()
    return c.patch(f"/v1/uploads/{uid}", content=data, headers=headers)


def tus_create(c: httpx.Client, length: int, filename: str = "data.bin") -> str:
    """Create a tus upload of ``length`` bytes named ``filename``; its id."""
    meta = f"filename {base64.b64encode(filename.encode()).decode()}"
    r = c.post("/v1/uploads", headers={**TUS, "Upload-Length": str(length),
                                       "Upload-Metadata": meta})
    assert r.status_code == 201, r.text
    assert r.headers["Tus-Resumable"] == "1.0.0"
    assert "Upload-Expires" in r.headers
    return str(r.headers["Location"].rsplit("/", 1)[1])


def patch_then_kill(c: httpx.Client, api: ApiProcess, uid: str, offset: int, first: bytes,
                    rest: bytes) -> None:
    """Stream one tus PATCH at ``offset`` whose body is ``first`` then ``rest``, and SIGKILL
    ``api`` once ``first`` has been sent and before ``rest`` is: the PATCH must fail."""
    sent, killed = threading.Event(), threading.Event()

    def body() -> Iterator[bytes]:
        yield first
        sent.set()
        killed.wait(60)
        yield rest

    errors: list[BaseException] = []

    def send() -> None:
        try:
            tus_patch(c, uid, offset, body())
        except httpx.HTTPError as exc:
            errors.append(exc)

    t = threading.Thread(target=send)
    t.start()
    assert sent.wait(60)
    api.kill()
    killed.set()
    t.join(60)
    assert errors, "the PATCH to a killed API must fail"


def upload_bytes(c: httpx.Client, name: str, data: bytes) -> str:
    """Create a tus upload named ``name`` with ``c`` and send ``data`` in one PATCH; its id."""
    uid = tus_create(c, len(data), name)
    r = c.patch(f"/v1/uploads/{uid}", content=data, headers={
        **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"})
    assert r.status_code == 204, r.text
    return uid


def s3_settings(s3: Any, prefix: str) -> dict[str, Any]:
    """The settings of the service's storage on ``s3`` (a ``tests.s3server.S3Server``)."""
    from tests.s3server import CREDENTIALS

    return {"s3_bucket": s3.bucket, "s3_prefix": prefix, "s3_endpoint_url": s3.endpoint_url,
            "s3_region": CREDENTIALS["region_name"],
            "s3_access_key_id": CREDENTIALS["aws_access_key_id"],
            "s3_secret_access_key": CREDENTIALS["aws_secret_access_key"]}


_SUITE_S3: list[Any] = []


def suite_s3() -> Any:
    """The test process's moto server under ``CLOTHLAYER_TEST_STORAGE=s3`` (started on first
    use, stopped when the process exits)."""
    if not _SUITE_S3:
        import atexit

        from tests.s3server import moto_server

        cm = moto_server()
        _SUITE_S3.append(cm.__enter__())
        atexit.register(cm.__exit__, None, None, None)
    return _SUITE_S3[0]


def on_s3(settings: Settings) -> bool:
    """Whether a service keeps its files on S3 (then no test may look for them in a folder)."""
    return settings.s3_bucket is not None


def stored_file(settings: Settings, key: str) -> Path:
    """A local path holding the stored object ``key`` (``sequences/<studio>/<dataset>/<id>.npz``,
    ``uploads/<studio>/<id>``, ...): the file itself on the folder, a fetched copy on S3."""
    from app.files import files_for

    return files_for(settings).local(key)


def stored_keys(settings: Settings, prefix: str) -> list[str]:
    """The keys of the objects stored under ``prefix`` (``sequences/<studio>``), from the folder
    or from the bucket (not the local cache), sorted."""
    from app.files import files_for
    from models_store.files import LocalFiles

    files = files_for(settings)
    if isinstance(files, LocalFiles):
        root = files.root
        return sorted(p.relative_to(root).as_posix() for p in (root / prefix).rglob("*")
                      if p.is_file())
    from models_store.s3files import S3Files

    assert isinstance(files, S3Files)
    full = files._key(prefix.rstrip("/") + "/")
    keys = [obj["Key"] for page in files.client.get_paginator("list_objects_v2").paginate(
        Bucket=files.bucket, Prefix=full) for obj in page.get("Contents", [])]
    return sorted(k[len(files._key("")):] for k in keys)


def group_alive(pgid: int) -> bool:
    """Whether any process of a process group (``serve`` and the workers it started) lives."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def kill_group(proc: subprocess.Popen[Any]) -> None:
    """SIGKILL what is left of the process group ``proc`` leads, then reap ``proc``."""
    if group_alive(proc.pid):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(30)


def wait_until(condition: Callable[[], Any], timeout: float = 30.0, interval: float = 0.05,
               message: str = "condition") -> Any:
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout}s waiting for {message}")
        time.sleep(interval)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _admin_url(url: str) -> str:
    return url.rsplit("/", 1)[0] + "/test" if not url.endswith("/test") else url


@contextlib.contextmanager
def postgres_database() -> Iterator[str]:
    """A fresh PostgreSQL database for this session, dropped afterwards."""
    name = f"clothlayer_test_{uuid.uuid4().hex[:10]}"
    admin = create_engine(POSTGRES_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    url = POSTGRES_URL.rsplit("/", 1)[0] + f"/{name}"
    try:
        yield url
    finally:
        with admin.connect() as conn:
            conn.execute(text(
                "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = :n"
            ), {"n": name})
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}"'))
        admin.dispose()


def settings_env(values: dict[str, Any]) -> dict[str, str]:
    return {f"CLOTHLAYER_{k.upper()}": str(v) for k, v in values.items() if v is not None}


class UvicornThread:
    """The API served over real HTTP from a thread of the test process."""

    def __init__(self, app: Any) -> None:
        self.port = free_port()
        config = uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning",
                                lifespan="off", timeout_keep_alive=30)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> UvicornThread:
        self.thread.start()
        wait_until(lambda: self.server.started, 15, message="uvicorn to start")
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(10)


@dataclass
class Worker:
    """A real ``celery worker`` process (solo pool) on the environment's broker and database."""

    env: dict[str, str]
    log_path: Path
    name: str = "w"
    #: The queues it consumes (all three, unless a test or benchmark splits them).
    queues: str = "default,synthesis,simulation"
    proc: subprocess.Popen[bytes] | None = None
    _log: Any = None

    def start(self) -> Worker:
        self._log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "celery", "-A", "workers.celery_app", "worker",
             "--pool=solo", "--concurrency=1", "-Q", self.queues,
             "--without-gossip", "--without-mingle", "--without-heartbeat",
             "-n", f"{self.name}-{uuid.uuid4().hex[:6]}@%h",
             "--loglevel=INFO"],
            cwd=ROOT, env=self.env, stdout=self._log, stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        return self

    def kill(self) -> None:
        """SIGKILL: the process dies mid-task without acknowledging anything."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.kill()
        if self._log is not None:
            self._log.close()
            self._log = None

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


@dataclass
class ApiProcess:
    """The API as its own process (``uvicorn --factory app.main:create_app``), its settings
    from the environment: it can be killed and started again like a deployed API."""

    env: dict[str, str]
    log_path: Path
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen[bytes] | None = None
    #: The code to run (another checkout, for a before/after benchmark).
    cwd: Path = ROOT

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> ApiProcess:
        log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "--factory", "app.main:create_app",
             "--host", "127.0.0.1", "--port", str(self.port), "--log-level", "warning"],
            cwd=self.cwd, env=self.env, stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True)
        log.close()

        def up() -> bool:
            assert self.proc is not None and self.proc.poll() is None, self.log_path.read_text()
            with contextlib.suppress(httpx.HTTPError):
                return httpx.get(f"{self.url}/healthz", timeout=2).status_code == 200
            return False

        wait_until(up, 60, 0.2, message="the API process to start")
        return self

    def kill(self) -> None:
        """SIGKILL: the API dies mid-request, as in a crash."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)


@dataclass
class ServiceEnv:
    backend: str
    values: dict[str, Any]
    runtime: Runtime
    tmp: Path
    server: UvicornThread | None = None
    workers: list[Worker] = field(default_factory=list)
    admin_key: str = ""

    @property
    def url(self) -> str:
        assert self.server is not None
        return self.server.url

    @property
    def env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("CLOTHLAYER_")}
        env.update(settings_env(self.values))
        env["PYTHONPATH"] = str(ROOT)
        env["ANNY_CACHE_DIR"] = str(self.values.get("anny_cache_dir", ""))
        env["WARP_CACHE_PATH"] = str(self.values.get("warp_cache_path", ""))
        return env

    def start_worker(self, name: str = "w",
                     queues: str = "default,synthesis,simulation") -> Worker:
        worker = Worker(self.env, self.tmp / f"worker-{name}-{len(self.workers)}.log", name,
                        queues)
        self.workers.append(worker.start())
        return worker

    def client(self, key: str | None = None, **kwargs: Any) -> httpx.Client:
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=120, **kwargs)

    def new_studio(self, name: str) -> str:
        """A studio with a member key; returns the key."""
        with self.client(self.admin_key) as c:
            studio = c.post("/v1/studios", json={"name": name})
            assert studio.status_code == 201, studio.text
            key = c.post(f"/v1/studios/{studio.json()['id']}/keys", json={"name": "k"})
            assert key.status_code == 201, key.text
            return str(key.json()["key"])

    def close(self) -> None:
        # Teardown: the environment (its database, broker prefix and folders) is discarded
        # next, so its workers are killed rather than warm-stopped. A warm shutdown checks
        # nothing here and took 4.2-4.5 s per worker on the SQLite broker (0.5-1.3 s on
        # Redis), longer when a job was still running (test_simulate: 9 s).
        for w in self.workers:
            w.kill()
            w.stop()  # closes its log
        if self.server is not None:
            self.server.stop()
        self.runtime.engine.dispose()


@contextlib.contextmanager
def service_env(
    backend: str, tmp: Path, *, broker_url: str | None = None, **overrides: Any
) -> Iterator[ServiceEnv]:
    """Database + broker + data folders + migrations + API server + admin key.

    ``backend`` is ``postgres`` or ``sqlite``, with ``+s3`` the files and store on the test
    process's moto server (as every service under ``CLOTHLAYER_TEST_STORAGE=s3``)."""
    from app.main import create_app

    database, _, storage = backend.partition("+")
    if storage not in ("", "s3"):
        raise ValueError(backend)

    with contextlib.ExitStack() as stack:
        values: dict[str, Any] = {
            **FAST_JOB_SETTINGS,
            "data_dir": tmp / "data",
            "store_dir": tmp / "store",
            "anny_cache_dir": CORE_CACHE / "anny",
            "warp_cache_path": CORE_CACHE / "warp",
            "secret_key": uuid.uuid4().hex,
        }
        if database == "postgres":
            values["database_url"] = stack.enter_context(postgres_database())
            values["broker_url"] = broker_url or REDIS_URL
            values["broker_key_prefix"] = f"cltest-{uuid.uuid4().hex[:8]}:"
        elif database == "sqlite":
            values["database_url"] = f"sqlite:///{tmp / 'data' / 'clothlayer.sqlite'}"
            values["broker_url"] = broker_url or f"sqla+sqlite:///{tmp / 'data' / 'broker.sqlite'}"
        else:
            raise ValueError(backend)
        if (storage == "s3" or TEST_STORAGE == "s3") and "s3_bucket" not in overrides:
            server = suite_s3()
            values.update(s3_settings(server, server.new_prefix()))
        values.update(overrides)
        settings = Settings(**values)
        runtime = Runtime(settings)
        runtime.ensure_dirs()
        upgrade(settings.resolved_database_url)
        prepare_broker(settings)
        env = ServiceEnv(backend=backend, values=values, runtime=runtime, tmp=tmp)
        stack.callback(env.close)
        with unit_of_work(runtime.session_factory) as session:
            env.admin_key = auth.bootstrap_admin(
                session, studio_name="operators", pepper=settings.secret_key
            ).secret
        env.server = UvicornThread(create_app(runtime)).start()
        yield env


def wait_job(client: httpx.Client, job_id: str, timeout: float = 60.0,
             states: tuple[str, ...] = ("succeeded", "failed", "cancelled")) -> dict[str, Any]:
    def done() -> dict[str, Any] | None:
        r = client.get(f"/v1/jobs/{job_id}")
        assert r.status_code == 200, r.text
        body: dict[str, Any] = r.json()
        return body if body["state"] in states else None

    return dict(wait_until(done, timeout, 0.1, message=f"job {job_id} to reach {states}"))


def redis_server(port: int, tmp: Path) -> subprocess.Popen[bytes]:
    exe = shutil.which("redis-server") or "redis-server"
    proc = subprocess.Popen(
        [exe, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
         "--daemonize", "no"],
        stdout=open(tmp / f"redis-{port}.log", "ab"), stderr=subprocess.STDOUT,
    )

    def up() -> bool:
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return True
        return False

    wait_until(up, 10, message="redis-server")
    return proc
