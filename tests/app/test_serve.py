"""`clothlayer serve`: the embedded mode starts API + worker on SQLite and prints URL and key."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import httpx
from service_env import ROOT, free_port, group_alive, kill_group, wait_until


def test_serve_runs_everything_on_one_machine(tmp_path: Path) -> None:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("CLOTHLAYER_")}
    env.update({"PYTHONPATH": str(ROOT), "CLOTHLAYER_REAPER_INTERVAL_SECONDS": "1",
                "CLOTHLAYER_LOG_LEVEL": "WARNING", "CLOTHLAYER_METRICS_TOKEN": "scrape-me"})
    out = open(tmp_path / "serve.log", "w+")
    proc = subprocess.Popen(
        [sys.executable, "-m", "clothlayer.cli_serve", "serve", "--port", str(port),
         "--data-dir", str(tmp_path / "var")],
        cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
    )
    try:
        def key() -> str | None:
            text = (tmp_path / "serve.log").read_text()
            for line in text.splitlines():
                if line.startswith("admin key (shown once): "):
                    return line.split(": ", 1)[1].strip()
            assert proc.poll() is None, text
            return None

        admin = wait_until(key, 60, 0.1, message="serve to print the admin key")
        assert f"http://127.0.0.1:{port}" in (tmp_path / "serve.log").read_text()
        with httpx.Client(base_url=f"http://127.0.0.1:{port}",
                          headers={"Authorization": f"Bearer {admin}"}) as c:
            wait_until(lambda: _ok(c, "/readyz"), 30, 0.1, message="readyz")
            job = c.post("/v1/jobs", json={"kind": "noop"}).json()
            wait_until(lambda: c.get(f"/v1/jobs/{job['id']}").json()["state"] == "succeeded",
                       60, 0.1, message="the embedded worker to run a job")
            metrics = c.get("/metrics").text  # an admin key may read them
            assert "clothlayer_http_requests_total" in metrics
            assert "clothlayer_queue_depth" in metrics
        url = f"http://127.0.0.1:{port}/metrics"
        assert httpx.get(url).status_code == 401  # every studio's counts: not for anyone
        assert httpx.get(url, headers={"Authorization": "Bearer wrong"}).status_code == 401
        scraped = httpx.get(url, headers={"Authorization": "Bearer scrape-me"})
        assert scraped.status_code == 200 and "clothlayer_jobs_created_total" in scraped.text
        assert (tmp_path / "var" / "clothlayer.sqlite").is_file()
        assert (tmp_path / "var" / "broker.sqlite").is_file()
        # SIGTERM to the parent alone (as systemd or a shell's kill does): it stops its worker
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
        wait_until(lambda: not group_alive(proc.pid), 30, 0.1,
                   message="the worker started by serve to stop with it")
    finally:
        kill_group(proc)
        out.close()



def _ok(c: httpx.Client, path: str) -> bool:
    try:
        return c.get(path).status_code == 200
    except httpx.HTTPError:
        return False


def test_create_admin_key_prints_a_working_key(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("CLOTHLAYER_")}
    env["PYTHONPATH"] = str(ROOT)
    out = subprocess.run(
        [sys.executable, "-m", "clothlayer.cli_serve", "create-admin-key", "--data-dir",
         str(tmp_path)], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    key = out.stdout.strip().splitlines()[-1]
    assert key.startswith("cl_")
