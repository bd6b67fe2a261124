"""Issue 24's two-host test: the API and two Celery worker processes, each with its own empty
local data folder and model-store cache, sharing only PostgreSQL, Redis and the S3 endpoint
(moto's server). The whole flow (upload, ingest, train, synthesize, download) passes with jobs
taken by both workers: worker A ingests alone, then worker B alone trains (from the canonical
arrays A stored in the bucket) and synthesizes, then both synthesize (A fetching the version B
published). No host keeps an upload, canonical arrays or a result outside its cache."""

from __future__ import annotations

import json
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from service_env import ServiceEnv, Worker, s3_settings, service_env, upload_bytes, wait_job

from app.db import unit_of_work
from app.models import SynthesisResultRecord
from tests.s3server import S3Server

pytestmark = pytest.mark.slow

TOPOLOGY = "notoes_collapse10pc"
CONFIG = {"n_components": 4, "max_iterations": 50}


@pytest.fixture(scope="module")
def hosts(s3_server: S3Server, tmp_path_factory: pytest.TempPathFactory
          ) -> Iterator[tuple[ServiceEnv, str, Path]]:
    prefix = s3_server.new_prefix()
    tmp = tmp_path_factory.mktemp("twohosts")
    with service_env("postgres", tmp, **s3_settings(s3_server, prefix)) as env:
        yield env, prefix, tmp


def _host_worker(env: ServiceEnv, tmp: Path, name: str) -> Worker:
    """A worker on "another host": its own empty data folder and store cache."""
    root = tmp / f"host-{name}"
    host_env = {**env.env, "CLOTHLAYER_DATA_DIR": str(root / "data"),
                "CLOTHLAYER_STORE_DIR": str(root / "store")}
    worker = Worker(host_env, tmp / f"worker-{name}.log", name)
    env.workers.append(worker.start())
    return worker


def _done_by(worker: Worker) -> set[str]:
    """The jobs ``worker`` ran to the end (its ``task done`` log lines)."""
    out = set()
    for line in worker.log().splitlines():
        try:  # celery prefixes what the task logs: "[... WARNING/MainProcess] {...}"
            record = json.loads(line[line.find("{"):])
        except ValueError:
            continue
        if isinstance(record, dict) and record.get("msg") == "task done":
            out.add(str(record.get("job_id")))
    return out


def _job_of(env: ServiceEnv, result: dict[str, Any]) -> str:
    with unit_of_work(env.runtime.session_factory) as session:
        row = session.get(SynthesisResultRecord, result["id"])
        assert row is not None
        return row.job_id


def _kept_files(data_dir: Path) -> list[Path]:
    """Files a host keeps outside its cache of fetched copies."""
    return [p for area in ("uploads", "sequences", "results")
            for p in (data_dir / area).rglob("*") if p.is_file()]


def _synthesize(c: httpx.Client, seq: Any, frames: int, shape: float) -> dict[str, Any]:
    r = c.post("/v1/models/skirt/versions/1/synthesize", json={
        "shape": {"height": shape}, "parameters": {},
        "motion": {"arrays": {"pose": seq.body.pose[:frames].tolist(),
                              "translation": seq.body.translation[:frames].tolist(),
                              "fps": 30}}})
    assert r.status_code == 200, r.text
    body: dict[str, Any] = r.json()
    return body


def _preview(env: ServiceEnv, source: str, item: str) -> dict[str, Any]:
    """The header of the dashboard's preview data of ``source``/``item`` (an admin session)."""
    import re
    import struct

    with env.client() as d:
        page = d.get("/dashboard/login")
        token = re.search(r'name="csrf_token" value="([^"]+)"', page.text)
        assert token is not None, page.text
        r = d.post("/dashboard/login", data={"key": env.admin_key, "csrf_token": token[1]})
        assert r.status_code == 303, r.text
        r = d.get(f"/dashboard/mesh/{source}/{item}")
        assert r.status_code == 200, r.text
    (size,) = struct.unpack("<I", r.content[:4])
    header: dict[str, Any] = json.loads(r.content[4:4 + size])
    return header


def test_two_hosts_share_only_the_database_broker_and_bucket(
        hosts: tuple[ServiceEnv, str, Path], s3_server: S3Server, tmp_path: Path) -> None:
    from clothlayer import formats
    from clothlayer.synthetic import generate_dataset

    env, prefix, tmp = hosts
    ds = generate_dataset(n_sequences=2, n_frames=30, topology=TOPOLOGY, garment="skirt",
                          seed=0)
    key = env.new_studio("two-hosts")
    a = _host_worker(env, tmp, "a")
    with env.client(key) as c:
        items = []
        for seq in ds.sequences:
            formats.write_sequence(tmp_path / f"{seq.name}.zip", seq.clothing)
            formats.write_body(tmp_path / f"{seq.name}.npz", seq.body)
            items.append({
                "name": seq.name, "fps": 30, "units": "m", "up_axis": "z",
                "clothing_upload_id": upload_bytes(c, f"{seq.name}.zip",
                                                   (tmp_path / f"{seq.name}.zip").read_bytes()),
                "body_upload_id": upload_bytes(c, f"{seq.name}.npz",
                                               (tmp_path / f"{seq.name}.npz").read_bytes())})
        d = c.post("/v1/datasets", json={"name": "skirts"}).json()
        r = c.post(f"/v1/datasets/{d['id']}/sequences", json={"sequences": items})
        assert r.status_code == 201, r.text
        ingest = r.json()["job"]["id"]
        seq_ids = [s["id"] for s in r.json()["dataset"]["sequences"]]
        a.stop()
        assert ingest in _done_by(a)

        b = _host_worker(env, tmp, "b")
        r = c.post("/v1/models/skirt/versions", json={"dataset_id": d["id"], "config": CONFIG})
        train = wait_job(c, r.json()["id"], 300)
        assert train["state"] == "succeeded", train
        one = _synthesize(c, ds.sequences[0], 10, 0.8)
        # the motion of a stored sequence: B reads the canonical arrays A wrote
        r = c.post("/v1/models/skirt/versions/1/synthesize", json={
            "shape": {"height": 0.5}, "parameters": {},
            "motion": {"sequence_id": seq_ids[1]}})
        assert r.status_code == 200, r.text
        two = r.json()
        b.stop()
        assert {train["id"], _job_of(env, one), _job_of(env, two)} <= _done_by(b)

        # both workers at once: A has never seen the model version B published
        a2, b2 = _host_worker(env, tmp, "a"), _host_worker(env, tmp, "b")
        with ThreadPoolExecutor(4) as pool:
            many = list(pool.map(lambda i: _synthesize(c, ds.sequences[i % 2], 8 + i,
                                                       0.2 * i), range(4)))
        ran = _done_by(a2) | _done_by(b2)
        assert {_job_of(env, m) for m in many} <= ran

        # downloads: the API streams each result from the bucket (converted formats too)
        for result in (one, two, *many):
            got = c.get(result["downloads"]["npz"])
            assert got.status_code == 200, got.text
            path = tmp_path / f"{result['id']}.npz"
            path.write_bytes(got.content)
            clothing = formats.read_mesh_sequence(path)
            assert clothing.n_frames == result["n_frames"]
            assert np.isfinite(clothing.vertices).all()
        zipped = c.get(one["downloads"]["zip"])
        assert zipped.status_code == 200 and zipped.content[:2] == b"PK"
        studio = c.get("/v1/me").json()["studio_id"]

    # the dashboard's previews, from the bucket: a stored sequence with the body meshes ingest
    # posed beside its arrays, and a result with its preview body and its error against the
    # stored sequence it took its motion from
    seq_view = _preview(env, "sequences", seq_ids[1])
    assert {"clothing_vertices", "body_vertices", "body_faces"} <= set(seq_view["arrays"])
    result_view = _preview(env, "results", two["id"])
    assert {"body_vertices", "error_mm"} <= set(result_view["arrays"]), result_view
    assert result_view["ground_truth"] == f"sequence {ds.sequences[1].name}"

    keys = {o["Key"][len(prefix) + 1:] for page in s3_server.client().get_paginator(
        "list_objects_v2").paginate(Bucket=s3_server.bucket, Prefix=prefix + "/")
        for o in page.get("Contents", [])}
    assert {f"uploads/{studio}/{i[f]}" for i in items
            for f in ("clothing_upload_id", "body_upload_id")} <= keys
    assert sum(k.startswith(f"sequences/{studio}/{d['id']}/") for k in keys) == 4  # + bodies
    assert f"results/{studio}/{one['id']}/clothing_obj.zip" in keys
    for data_dir in (env.runtime.settings.data_dir, tmp / "host-a" / "data",
                     tmp / "host-b" / "data"):
        assert _kept_files(data_dir) == [], data_dir
