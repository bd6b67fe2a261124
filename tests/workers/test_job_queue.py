"""Jobs through a real broker and a real Celery worker process: idempotent claims, cooperative
cancellation, re-delivery after SIGKILL, lost messages found and re-sent, a broker restart."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from service_env import ServiceEnv, free_port, redis_server, service_env, wait_job, wait_until

from app.db import unit_of_work
from app.models import Job
from app.services import jobs


@pytest.fixture(scope="module", params=["postgres", "sqlite"])
def wenv(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[ServiceEnv]:
    with service_env(request.param, tmp_path_factory.mktemp(f"w-{request.param}")) as env:
        env.start_worker()
        yield env


def _job(c: httpx.Client, kind: str, **params: float) -> dict:
    r = c.post("/v1/jobs", json={"kind": kind, "params": params})
    assert r.status_code == 202, r.text
    return dict(r.json())


def test_noop_job_runs_on_the_worker(wenv: ServiceEnv) -> None:
    key = wenv.new_studio(f"ops-{wenv.backend}")
    with wenv.client(key) as c:
        job = _job(c, "noop")
        assert job["state"] == "queued"
        done = wait_job(c, job["id"], 60)
    assert done["state"] == "succeeded", done
    assert done["progress"] == 1.0 and done["attempts"] == 1
    assert any("succeeded" in line["message"] for line in done["log"])


def test_a_message_for_a_finished_job_is_a_no_op(wenv: ServiceEnv) -> None:
    key = wenv.new_studio(f"idem-{wenv.backend}")
    with wenv.client(key) as c:
        job = _job(c, "noop")
        wait_job(c, job["id"])
        assert jobs.run_job(wenv.runtime, job["id"]).startswith("not claimed")
        wenv.runtime.queue.send(job["id"], "default")  # a duplicate message
        after = wait_job(c, job["id"])
    assert after["attempts"] == 1


def test_cancellation_really_stops_the_work(wenv: ServiceEnv) -> None:
    key = wenv.new_studio(f"cancel-{wenv.backend}")
    with wenv.client(key) as c:
        job = _job(c, "sleep", seconds=120)
        wait_job(c, job["id"], 60, states=("running",))
        r = c.post(f"/v1/jobs/{job['id']}/cancel")
        assert r.status_code == 200 and r.json()["cancel_requested"]
        done = wait_job(c, job["id"], 10)
        assert done["state"] == "cancelled"
        # The worker is free again: the next job runs at once.
        nxt = wait_job(c, _job(c, "noop")["id"], 30)
        assert nxt["state"] == "succeeded"
        assert c.post(f"/v1/jobs/{job['id']}/cancel").status_code == 409
        # A queued job is cancelled without a worker.
        with unit_of_work(wenv.runtime.session_factory) as s:
            queued = jobs.create_job(s, _NoQueue(), studio_id=done["studio_id"], kind="noop",
                                     params={})
        r = c.post(f"/v1/jobs/{queued.id}/cancel")
        assert r.json()["state"] == "cancelled"


class _NoQueue:
    """A queue that loses every message (as a broker restart would)."""

    def send(self, job_id: str, queue: str) -> None:
        pass

    def ping(self) -> None:
        pass


def test_lost_messages_are_found_and_resent(wenv: ServiceEnv) -> None:
    key = wenv.new_studio(f"lost-{wenv.backend}")
    with wenv.client(key) as c:
        studio = c.get("/v1/me").json()["studio_id"]
        with unit_of_work(wenv.runtime.session_factory) as s:
            ids = [jobs.create_job(s, _NoQueue(), studio_id=studio, kind="noop", params={}).id
                   for _ in range(3)]
        # The worker's reaper re-sends them once they are older than job_requeue_after_seconds.
        for job_id in ids:
            assert wait_job(c, job_id, 60)["state"] == "succeeded"


def test_sse_stream_reports_progress_to_the_end(wenv: ServiceEnv) -> None:
    key = wenv.new_studio(f"sse-{wenv.backend}")
    with wenv.client(key) as c:
        job = _job(c, "sleep", seconds=1.5)
        events: list[str] = []
        with c.stream("GET", f"/v1/jobs/{job['id']}/events", params={"poll": 0.1}) as r:
            assert r.status_code == 200
            assert r.headers["content-type"].startswith("text/event-stream")
            for line in r.iter_lines():
                if line.startswith("event: "):
                    events.append(line[7:])
    assert events[-1] == "end" and "job" in events and "log" in events


def test_sigkill_mid_job_is_redelivered_and_succeeds(wenv: ServiceEnv) -> None:
    key = wenv.new_studio(f"kill-{wenv.backend}")
    worker = wenv.workers[0]
    with wenv.client(key) as c:
        job = _job(c, "sleep", seconds=4)
        wait_until(lambda: c.get(f"/v1/jobs/{job['id']}").json()["progress"] > 0.1, 60,
                   message="the job to be under way")
        worker.kill()
        replacement = wenv.start_worker("replacement")
        done = wait_job(c, job["id"], 90)
        wenv.workers.remove(worker)
    assert done["state"] == "succeeded", (done, replacement.log()[-3000:])
    assert done["attempts"] == 2
    assert done["result"]["attempt"] == 2
    with unit_of_work(wenv.runtime.session_factory) as s:
        row = s.get(Job, job["id"])
        assert row is not None and row.state == "succeeded"


def test_redis_restart_with_queued_jobs(tmp_path_factory: pytest.TempPathFactory) -> None:
    tmp: Path = tmp_path_factory.mktemp("redis-restart")
    port = free_port()
    redis = redis_server(port, tmp)
    try:
        with service_env("postgres", tmp, broker_url=f"redis://127.0.0.1:{port}/0") as env:
            key = env.new_studio("restart")
            with env.client(key) as c:
                # Queue jobs while no worker runs, then lose the broker and everything in it.
                ids = [_job(c, "noop")["id"] for _ in range(4)]
                ids.append(_job(c, "sleep", seconds=0.2)["id"])
                redis.kill()
                redis.wait(10)
                redis = redis_server(port, tmp)
                env.start_worker()
                for job_id in ids:
                    assert wait_job(c, job_id, 90)["state"] == "succeeded"
    finally:
        redis.kill()
        redis.wait(10)
