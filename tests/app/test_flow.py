"""The whole flow over HTTP with a real worker: two studios; a tus upload in several chunks,
interrupted and resumed, of an OBJ-zip sequence with its body; ingest; training; a version; an
alias; synthesis by alias for a new body shape and a new motion; every download format; the
result equals what the core computes directly. Then isolation, bad inputs and a SIGKILL during
training. Runs on PostgreSQL + Redis and on the embedded SQLite mode."""

from __future__ import annotations

import base64
import hashlib
import io
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from numpy.testing import assert_allclose
from service_env import ALSO_ON_S3, ServiceEnv, service_env, stored_keys, wait_job, wait_until
from tusclient import client as tus_client

pytestmark = pytest.mark.slow

TUS = {"Tus-Resumable": "1.0.0"}
TOPOLOGY = "notoes_collapse10pc"
CONFIG = {"n_components": 8, "max_iterations": 150}


@pytest.fixture(scope="session")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Two generated sequences as OBJ zips + body npz files, and a new motion."""
    from clothlayer import formats
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.motion import WalkParameters, walk
    from clothlayer.synthetic import generate_dataset

    root = tmp_path_factory.mktemp("data")
    ds = generate_dataset(n_sequences=2, n_frames=40, topology=TOPOLOGY, garment="skirt", seed=0)
    files = []
    for seq in ds.sequences:
        formats.write_sequence(root / f"{seq.name}.zip", seq.clothing)
        formats.write_body(root / f"{seq.name}_body.npz", seq.body)
        files.append((seq.name, root / f"{seq.name}.zip", root / f"{seq.name}_body.npz"))
    body = load_body_model(f"anny:{TOPOLOGY}")
    pose, translation = walk(body.joint_names, 30, 30.0, WalkParameters(speed=1.3, cadence=1.0))
    return {"files": files, "dataset": ds, "pose": pose, "translation": translation,
            "root": root}


@pytest.fixture(scope="module", params=["postgres", "sqlite", *ALSO_ON_S3])
def fenv(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[ServiceEnv]:
    with service_env(request.param, tmp_path_factory.mktemp(f"flow-{request.param}")) as env:
        env.start_worker()
        yield env


def tus_upload(env: ServiceEnv, key: str, path: Path, interrupt: bool = False) -> str:
    auth = {"Authorization": f"Bearer {key}"}
    client = tus_client.TusClient(f"{env.url}/v1/uploads", headers=auth)
    size = path.stat().st_size
    chunk = max(size // 4 + 1, 1)
    uploader = client.uploader(str(path), chunk_size=chunk, metadata={"filename": path.name},
                               upload_checksum=True)
    if interrupt:
        uploader.upload_chunk()  # then the connection "drops"
        url = uploader.url
        uploader = tus_client.TusClient(f"{env.url}/v1/uploads", headers=auth).uploader(
            str(path), chunk_size=chunk, url=url, upload_checksum=True)
        assert 0 < uploader.offset < size
    uploader.upload()
    assert uploader.url is not None
    return str(uploader.url).rsplit("/", 1)[1]


def raw_upload(c: httpx.Client, name: str, data: bytes) -> str:
    meta = f"filename {base64.b64encode(name.encode()).decode()}"
    r = c.post("/v1/uploads", headers={**TUS, "Upload-Length": str(len(data)),
                                       "Upload-Metadata": meta})
    assert r.status_code == 201, r.text
    uid = r.headers["Location"].rsplit("/", 1)[1]
    if data:
        r = c.patch(f"/v1/uploads/{uid}", content=data, headers={
            **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"})
        assert r.status_code == 204, r.text
    return uid


class Flow:
    """What the first test built, for the tests after it."""

    state: dict[str, dict[str, Any]] = {}


def test_full_flow(fenv: ServiceEnv, data: dict[str, Any]) -> None:
    key_a = fenv.new_studio("studio-a")
    key_b = fenv.new_studio("studio-b")
    with fenv.client(key_a) as a:
        items = []
        for i, (name, clothing, body) in enumerate(data["files"]):
            items.append({
                "name": name,
                "clothing_upload_id": tus_upload(fenv, key_a, clothing, interrupt=(i == 0)),
                "body_upload_id": tus_upload(fenv, key_a, body),
                "fps": 30, "units": "m", "up_axis": "z",
            })
        ds = a.post("/v1/datasets", json={"name": "skirts"}).json()
        r = a.post(f"/v1/datasets/{ds['id']}/sequences", json={"sequences": items})
        assert r.status_code == 201, r.text
        body = r.json()
        assert body["job"]["state"] == "succeeded"
        assert [s["name"] for s in body["dataset"]["sequences"]] == [f[0] for f in data["files"]]
        assert body["dataset"]["content_hash"]

        r = a.post("/v1/models/skirt/versions", json={"dataset_id": ds["id"], "config": CONFIG})
        assert r.status_code == 202, r.text
        job = wait_job(a, r.json()["id"], 300)
        assert job["state"] == "succeeded", job
        assert job["result"]["version"] == 1
        version = a.get("/v1/models/skirt/versions/1").json()
        manifest = version["manifest"]
        assert manifest["dataset_hash"] == body["dataset"]["content_hash"]
        assert manifest["config"]["n_components"] == CONFIG["n_components"]
        assert manifest["code_version"] and manifest["created_by"]
        assert set(manifest["files"]) >= {"manifest.json"} and all(
            len(h) == 64 for h in manifest["files"].values())

        r = a.put("/v1/models/skirt/aliases/production", json={"version": 1})
        assert r.status_code == 200, r.text
        assert a.get("/v1/models/skirt").json()["aliases"] == {"production": 1}

        shape = {"height": 0.8, "weight": 0.3}
        request = {
            "shape": shape,
            "motion": {"arrays": {"pose": data["pose"].tolist(),
                                  "translation": data["translation"].tolist(), "fps": 30}},
            "parameters": {},
        }
        r = a.post("/v1/models/skirt/versions/production/synthesize", json=request)
        assert r.status_code == 200, r.text
        result = r.json()
        assert result["version"] == 1 and result["n_frames"] == 30
        assert isinstance(result["warnings"], list)

        downloads = {}
        for fmt, url in result["downloads"].items():
            d = a.get(url)
            assert d.status_code == 200, (fmt, d.text[:300])
            assert len(d.content) > 100
            downloads[fmt] = d.content
        assert set(downloads) == {"npz", "zip", "pc2", "glb", "usdc"}
        assert downloads["glb"][:4] == b"glTF"
        assert downloads["usdc"][:8] == b"PXR-USDC"  # opened and checked in test_result_usd
        assert zipfile.ZipFile(io.BytesIO(downloads["zip"])).namelist()

        # The service's answer is what the core computes for the same request.
        from clothlayer import formats
        from clothlayer.model import ClothingModel
        from clothlayer.synthesis import synthesize

        studio_a = a.get("/v1/me").json()["studio_id"]
        model = ClothingModel.load(fenv.runtime.store.version_dir(studio_a, "skirt", 1))
        direct = synthesize(model, pose=data["pose"], translation=data["translation"],
                            shape=shape, parameters={}, fps=30.0)
        npz_path = data["root"] / f"result-{fenv.backend}.npz"
        npz_path.write_bytes(downloads["npz"])
        served = formats.read_mesh_sequence(npz_path)
        assert_allclose(served.vertices, direct.clothing.vertices, atol=1e-6)
        assert result["warnings"] == direct.warnings
        # with the core's quality report, in the result and in the job that made it
        assert direct.quality is not None
        assert result["quality"]["verdict"] == direct.quality.verdict
        assert result["quality"]["reasons"] == direct.quality.reasons
        assert_allclose(result["quality"]["penetration_max_mm"],
                        direct.quality.penetration_max_mm, atol=1e-6)
        synth_jobs = [j for j in a.get("/v1/jobs").json()["items"] if j["kind"] == "synthesize"]
        made = [j for j in synth_jobs if (j["result"] or {}).get("result_id") == result["id"]]
        assert made and made[0]["result"]["quality"] == result["quality"]

        # Synthesis by a stored sequence's motion, too.
        seq_id = body["dataset"]["sequences"][0]["id"]
        r = a.post("/v1/models/skirt/versions/1/synthesize",
                   json={"motion": {"sequence_id": seq_id}, "shape": {}})
        assert r.status_code == 200, r.text

        # And by a procedural walk, as the CLI's --walk: the core's walk on the model's body
        walk_options = {"speed": 1.2, "cadence": 1.1, "turn_rate": 0.2}
        r = a.post("/v1/models/skirt/versions/1/synthesize", json={
            "motion": {"walk": {"frames": 12, **walk_options}}, "shape": shape})
        assert r.status_code == 200, r.text
        assert r.json()["n_frames"] == 12
        npz_walk = data["root"] / f"walk-result-{fenv.backend}.npz"
        npz_walk.write_bytes(a.get(r.json()["downloads"]["npz"]).content)
        from clothlayer.body import load_body_model
        from clothlayer.motion import WalkParameters, walk

        walk_pose, walk_translation = walk(load_body_model(model.body_model).joint_names, 12,
                                           model.fps, WalkParameters(**walk_options))
        direct_walk = synthesize(model, pose=walk_pose, translation=walk_translation,
                                 shape=shape, parameters={}, fps=model.fps)
        assert_allclose(formats.read_mesh_sequence(npz_walk).vertices,
                        direct_walk.clothing.vertices, atol=1e-6)
        r = a.post("/v1/models/skirt/versions/1/synthesize",
                   json={"motion": {"walk": {}, "sequence_id": seq_id}})
        assert r.status_code == 422, r.text
        assert r.json()["detail"]["field"] == "motion.walk"

        # And by an uploaded BVH clip (the CMU walk, its first 60 frames), retargeted on Anny
        # and resampled to the model's frame rate.
        cmu = Path(__file__).resolve().parents[2].parent / "shared/data/motion/cmu"
        if (cmu / "scaled_131_01.bvh").is_file():
            text = (cmu / "scaled_131_01.bvh").read_text()
            head, _, motion = text.partition("MOTION")
            lines = motion.strip().splitlines()
            clip = data["root"] / f"walk-{fenv.backend}.bvh"
            clip.write_text(head + "MOTION\nFrames: 60\n" + lines[1] + "\n"
                            + "\n".join(lines[2:62]) + "\n")
            bvh_id = tus_upload(fenv, key_a, clip)
            r = a.post("/v1/models/skirt/versions/production/synthesize",
                       json={"motion": {"bvh_upload_id": bvh_id}, "shape": {}})
            assert r.status_code in (200, 202), r.text
            if r.status_code == 202:  # the worker took longer than the synchronous wait
                assert wait_job(a, r.json()["job"]["id"], 300)["state"] == "succeeded"
                r = a.get(f"/v1/jobs/{r.json()['job']['id']}/result")
                assert r.status_code == 200, r.text
            # 60 frames of 120 fps mocap, resampled to the model's 30 fps: 0.49 s, 15 frames
            assert r.json()["n_frames"] == 15

    Flow.state[fenv.backend] = {
        "a": key_a, "b": key_b, "dataset": ds["id"], "job": job["id"], "result": result["id"],
        "sequence": seq_id, "upload": items[0]["clothing_upload_id"], "request": request,
    }


def test_studio_b_sees_nothing_of_studio_a(fenv: ServiceEnv) -> None:
    s = Flow.state.get(fenv.backend)
    if s is None:
        pytest.skip("the flow did not run")
    with fenv.client(s["b"]) as b:
        for path in (f"/v1/datasets/{s['dataset']}", f"/v1/jobs/{s['job']}",
                     f"/v1/jobs/{s['job']}/events", "/v1/models/skirt",
                     "/v1/models/skirt/versions", "/v1/models/skirt/versions/1",
                     f"/v1/results/{s['result']}", f"/v1/uploads/{s['upload']}",
                     *[f"/v1/results/{s['result']}/files/{f}" for f in ("npz", "glb")]):
            r = b.get(path)
            assert r.status_code == 404, (path, r.status_code)
            assert r.json()["error"] == "not_found"
        assert b.get("/v1/datasets").json()["items"] == []
        assert b.get("/v1/models").json()["items"] == []
        assert b.get("/v1/jobs").json()["items"] == []
        r = b.post("/v1/models/skirt/versions/production/synthesize", json=s["request"])
        assert r.status_code == 404
        r = b.post(f"/v1/jobs/{s['job']}/cancel")
        assert r.status_code == 404
        r = b.put("/v1/models/skirt/aliases/production", json={"version": 1})
        assert r.status_code == 404
        # B cannot use A's sequence as motion, nor A's uploads in its own dataset.
        own = b.post("/v1/datasets", json={"name": "mine"}).json()
        r = b.post(f"/v1/datasets/{own['id']}/sequences", json={"sequences": [{
            "name": "x", "clothing_upload_id": s["upload"], "body_upload_id": s["upload"]}]})
        assert r.status_code == 404, r.text
    with fenv.client(s["a"]) as a:
        assert a.get(f"/v1/results/{s['result']}").status_code == 200


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, content in members.items():
            z.writestr(name, content)
    return buf.getvalue()


def _obj(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces.tolist()]
    return ("\n".join(lines) + "\n").encode()


def test_bad_inputs_get_a_clear_4xx_and_store_nothing(fenv: ServiceEnv,
                                                      data: dict[str, Any]) -> None:
    seq = data["dataset"].sequences[0]
    faces = seq.clothing.faces
    frames = [_obj(v, faces) for v in seq.clothing.vertices[:3]]
    good_zip = data["files"][0][1].read_bytes()
    nan_frame = seq.clothing.vertices[1].copy()
    nan_frame[5] = np.nan
    bomb = io.BytesIO()
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("frame_0000.obj", b"v 0 0 0\n" + b" " * (200 * 1024 * 1024))
    cases = {
        "truncated zip": good_zip[: len(good_zip) // 2],
        "path traversal": _zip({"frame_0000.obj": frames[0], "../../x": frames[1]}),
        "zip bomb": bomb.getvalue(),
        "NaN vertices": _zip({"frame_0000.obj": frames[0], "frame_0001.obj": _obj(nan_frame, faces),
                              "frame_0002.obj": frames[2]}),
        "topology change": _zip({"frame_0000.obj": frames[0],
                                 "frame_0001.obj": _obj(seq.clothing.vertices[1][:-3],
                                                        faces[faces.max(axis=1) < len(
                                                            seq.clothing.vertices[1]) - 3]),
                                 "frame_0002.obj": frames[2]}),
    }
    key = fenv.new_studio(f"bad-inputs-{fenv.backend}")
    body_bytes = data["files"][0][2].read_bytes()
    with fenv.client(key) as c:
        ds = c.post("/v1/datasets", json={"name": "bad"}).json()
        body_id = raw_upload(c, "body.npz", body_bytes)
        for label, content in cases.items():
            uid = raw_upload(c, f"{label.replace(' ', '_')}.zip", content)
            r = c.post(f"/v1/datasets/{ds['id']}/sequences", json={"sequences": [
                {"name": "s", "clothing_upload_id": uid, "body_upload_id": body_id}]})
            assert 400 <= r.status_code < 500, (label, r.status_code, r.text[:500])
            err = r.json()
            assert err["error"] == "invalid_data", (label, err)
            problem = err["detail"]["problems"][0]
            assert problem["message"] and problem.get("file"), (label, problem)
            if label in ("NaN vertices", "topology change"):
                assert problem.get("frame") == 1, (label, problem)
        after = c.get(f"/v1/datasets/{ds['id']}").json()
        assert after["sequences"] == []
        studio = c.get("/v1/me").json()["studio_id"]
        assert stored_keys(fenv.runtime.settings, f"sequences/{studio}") == []

        # Malformed JSON, unknown fields and unknown parameter names.
        r = c.post("/v1/datasets", content=b'{"name": ', headers={"Content-Type":
                                                                  "application/json"})
        assert r.status_code == 422 and r.json()["error"] == "validation_error"
        r = c.post("/v1/datasets", json={"name": "x", "colour": "red"})
        assert r.status_code == 422 and "colour" in json.dumps(r.json()["detail"])
    s = Flow.state.get(fenv.backend)
    if s is None:
        return
    with fenv.client(s["a"]) as a:
        req = dict(s["request"], parameters={"stiffness": 3.0})
        r = a.post("/v1/models/skirt/versions/production/synthesize", json=req)
        assert r.status_code == 422, r.text
        assert "stiffness" in json.dumps(r.json()["detail"])
        r = a.post("/v1/models/skirt/versions", json={"dataset_id": s["dataset"],
                                                      "config": {"n_componentz": 3}})
        assert r.status_code == 422, r.text  # refused before any job is queued
        assert r.json()["detail"][0]["loc"] == ["body", "config", "n_componentz"]
        assert a.get("/v1/models/skirt").json()["versions"] == [1]


def test_worker_killed_during_training(fenv: ServiceEnv) -> None:
    s = Flow.state.get(fenv.backend)
    if s is None:
        pytest.skip("the flow did not run")
    store = fenv.runtime.store
    with fenv.client(s["a"]) as a:
        r = a.post("/v1/models/killed/versions", json={
            "dataset_id": s["dataset"], "config": {**CONFIG, "max_iterations": 3000}})
        job_id = r.json()["id"]
        wait_until(lambda: a.get(f"/v1/jobs/{job_id}").json()["stage"] in (
            "association", "offsets", "subspace", "regression", "evaluation"), 120, 0.02,
            message="training to be under way")
        victim = fenv.workers[0]
        victim.kill()
        fenv.workers.remove(victim)
        assert a.get(f"/v1/jobs/{job_id}").json()["state"] == "running"
        assert a.get("/v1/models/killed").json()["versions"] == []
        fenv.start_worker("after-kill")
        job = wait_job(a, job_id, 300)
        assert job["state"] == "succeeded", job
        assert job["attempts"] == 2
        assert a.get("/v1/models/killed").json()["versions"] == [1]
    studio = a.get("/v1/me").json()["studio_id"] if False else None  # noqa: F841
    versions_dir = next(store.root.glob("*/killed/versions"))
    assert sorted(p.name for p in versions_dir.iterdir()) == ["1"]
    assert list(store.staging_root.iterdir()) == []
    hashes = json.loads((versions_dir / "1" / "version.json").read_text())["files"]
    for rel, digest in hashes.items():
        assert hashlib.sha256((versions_dir / "1" / rel).read_bytes()).hexdigest() == digest
