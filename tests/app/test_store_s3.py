"""The service with its model store on S3 (moto's server): a worker trains and publishes a
version into the bucket, the API lists it, moves an alias and synthesizes by that alias (the
worker fetches the version from the bucket, checksummed). Settings decide the backend: without
``CLOTHLAYER_S3_BUCKET`` the store is the local folder, as before."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from service_env import ServiceEnv, service_env, upload_bytes, wait_job

from app.runtime import Runtime
from app.settings import Settings
from models_store import LocalStorage, ModelStore
from tests.s3server import CREDENTIALS, S3Server

pytestmark = pytest.mark.slow

TOPOLOGY = "notoes_collapse10pc"


def _s3_settings(s3: S3Server, prefix: str) -> dict[str, Any]:
    return {"s3_bucket": s3.bucket, "s3_prefix": prefix, "s3_endpoint_url": s3.endpoint_url,
            "s3_region": CREDENTIALS["region_name"],
            "s3_access_key_id": CREDENTIALS["aws_access_key_id"],
            "s3_secret_access_key": CREDENTIALS["aws_secret_access_key"]}


def test_settings_choose_the_backend(s3_server: S3Server, tmp_path: Path) -> None:
    local = Runtime(Settings(data_dir=tmp_path)).store
    assert isinstance(local.storage, LocalStorage) and local.root == tmp_path / "models"
    from models_store.s3 import S3Storage

    s3 = Runtime(Settings(data_dir=tmp_path, **_s3_settings(s3_server, "p"))).store
    assert isinstance(s3.storage, S3Storage) and s3.storage.prefix == "p"
    assert s3.root == tmp_path / "models"  # the local cache of fetched versions
    s3.check_writable()
    with pytest.raises(ValueError, match="together"):
        Settings(s3_bucket="b", s3_access_key_id="only-the-id")
    assert "secret" not in repr(Settings(**_s3_settings(s3_server, "p")))


@pytest.fixture(scope="module")
def s3env(s3_server: S3Server, tmp_path_factory: pytest.TempPathFactory
          ) -> Iterator[tuple[ServiceEnv, str]]:
    prefix = s3_server.new_prefix()
    with service_env("sqlite", tmp_path_factory.mktemp("s3store"),
                     **_s3_settings(s3_server, prefix)) as env:
        env.start_worker()
        yield env, prefix


def _upload_file(c: httpx.Client, path: Path) -> str:
    return upload_bytes(c, path.name, path.read_bytes())


def test_train_and_synthesize_on_s3(s3env: tuple[ServiceEnv, str], s3_server: S3Server,
                                    tmp_path: Path) -> None:
    from clothlayer import formats
    from clothlayer.synthetic import generate_dataset

    env, prefix = s3env
    assert httpx.get(f"{env.url}/readyz").json()["checks"]["store"] == "ok"
    ds = generate_dataset(n_sequences=1, n_frames=30, topology=TOPOLOGY, garment="skirt",
                          seed=0)
    seq = ds.sequences[0]
    formats.write_sequence(tmp_path / "c.zip", seq.clothing)
    formats.write_body(tmp_path / "b.npz", seq.body)
    key = env.new_studio("s3-studio")
    with env.client(key) as a:
        d = a.post("/v1/datasets", json={"name": "skirts"}).json()
        r = a.post(f"/v1/datasets/{d['id']}/sequences", json={"sequences": [{
            "name": "s0", "clothing_upload_id": _upload_file(a, tmp_path / "c.zip"),
            "body_upload_id": _upload_file(a, tmp_path / "b.npz"),
            "fps": 30, "units": "m", "up_axis": "z"}]})
        assert r.status_code == 201, r.text
        r = a.post("/v1/models/skirt/versions", json={
            "dataset_id": d["id"], "config": {"n_components": 4, "max_iterations": 50}})
        job = wait_job(a, r.json()["id"], 300)
        assert job["state"] == "succeeded", job
        studio = a.get("/v1/me").json()["studio_id"]
        manifest = a.get("/v1/models/skirt/versions/1").json()["manifest"]

        # the version is in the bucket: its manifest and every file it lists
        out = s3_server.client().list_objects_v2(Bucket=s3_server.bucket, Prefix=prefix + "/")
        keys = {o["Key"] for o in out["Contents"]}
        base = f"{prefix}/{studio}/skirt"
        assert f"{base}/versions/1/version.json" in keys
        assert {f"{base}/{manifest['objects']}/{rel}" for rel in manifest["files"]} <= keys
        stored = json.loads(s3_server.client().get_object(
            Bucket=s3_server.bucket, Key=f"{base}/versions/1/version.json")["Body"].read())
        assert stored == manifest

        r = a.put("/v1/models/skirt/aliases/production", json={"version": 1})
        assert r.status_code == 200, r.text
        assert f"{base}/aliases/production" in {o["Key"] for o in s3_server.client(
        ).list_objects_v2(Bucket=s3_server.bucket, Prefix=prefix + "/")["Contents"]}
        r = a.post("/v1/models/skirt/versions/production/synthesize", json={
            "shape": {"height": 0.8}, "parameters": {},
            "motion": {"arrays": {"pose": seq.body.pose[:10].tolist(),
                                  "translation": seq.body.translation[:10].tolist(),
                                  "fps": 30}}})
        assert r.status_code == 200, r.text
        assert r.json()["version"] == 1 and r.json()["n_frames"] == 10
        assert a.get(r.json()["downloads"]["npz"]).status_code == 200

    # another host, with an empty cache, reads the same version from the bucket, checksummed
    other = Runtime(Settings(data_dir=tmp_path / "other", **_s3_settings(s3_server, prefix)))
    store: ModelStore = other.store
    info = store.get(studio, "skirt", store.resolve(studio, "skirt", "production"), verify=True)
    assert info.path.is_relative_to(tmp_path / "other") and info.manifest == manifest
