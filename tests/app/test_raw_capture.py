"""A raw capture with no body, end to end over HTTP with a real worker (issue 4): an OBJ zip of
a dressed person in centimetres, Y-up, uploaded over tus; ingest detects the units and axis,
estimates the body under the clothing on the small Anny topology, stores it with its per-frame
outside report; a version is trained on it and synthesizes. Plus the 422s for unknown
estimation options and body models, and cancellation during estimation. PostgreSQL + Redis and
the embedded SQLite mode."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose
from service_env import (
    ServiceEnv,
    service_env,
    stored_file,
    stored_keys,
    wait_job,
    wait_until,
)
from test_flow import tus_upload

pytestmark = pytest.mark.slow

TOPOLOGY = "notoes_collapse10pc"
BODY_MODEL = f"anny:{TOPOLOGY}"
#: Few iterations: the point is the wiring, not the fit (tests/clothlayer/test_estimation.py
#: checks the fit's accuracy).
ESTIMATION = {"init_iterations": 20, "track_iterations": 6, "refine_iterations": 10}
CONFIG = {"n_components": 4, "max_iterations": 50}


@pytest.fixture(scope="module")
def capture(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """An 8-frame synthetic dressed capture written as cm, Y-up OBJs (no body file)."""
    from clothlayer import formats
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.known_truth import dressed_capture
    from clothlayer.sequence import MeshSequence
    from clothlayer.synthetic import generate_dataset

    root = tmp_path_factory.mktemp("raw")
    body = load_body_model(BODY_MODEL)
    ds = generate_dataset(n_sequences=1, n_frames=8, topology=TOPOLOGY, garment="shirt")
    cap = dressed_capture(ds.sequences[0], body)
    v = cap.clothing.vertices
    # Z-up metres -> Y-up centimetres: the inverse of the proper rotation the reader applies
    y_up_cm = np.stack([v[..., 0], v[..., 2], -v[..., 1]], axis=-1) * 100.0
    path = root / "capture.zip"
    formats.write_sequence(path, MeshSequence(y_up_cm, cap.clothing.faces, fps=30.0))
    return {"path": path, "capture": cap}


@pytest.fixture(scope="module", params=["postgres", "sqlite"])
def renv(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[ServiceEnv]:
    with service_env(request.param, tmp_path_factory.mktemp(f"raw-{request.param}")) as env:
        env.start_worker()
        yield env


def test_raw_capture_is_estimated_trained_and_synthesized(renv: ServiceEnv,
                                                         capture: dict[str, Any]) -> None:
    key = renv.new_studio("capture-stage")
    with renv.client(key) as c:
        upload = tus_upload(renv, key, capture["path"], interrupt=True)
        ds = c.post("/v1/datasets", json={"name": "raw"}).json()
        r = c.post(f"/v1/datasets/{ds['id']}/sequences", json={
            "sequences": [{"name": "take_01", "clothing_upload_id": upload, "units": "auto",
                           "up_axis": "auto", "fps": 30}],
            "body_model": BODY_MODEL, "estimation": ESTIMATION,
        })
        assert r.status_code == 202, r.text  # estimation never holds the request
        job = wait_job(c, r.json()["job"]["id"], 240)
        assert job["state"] == "succeeded", job
        log = [line["message"] for line in c.get(f"/v1/jobs/{job['id']}").json()["log"]]
        assert any("detected units 'cm' and up axis 'y'" in m for m in log), log
        assert any(m.startswith("take_01: estimation done") for m in log), log

        seq = c.get(f"/v1/datasets/{ds['id']}").json()["sequences"][0]
        meta = seq["metadata"]
        assert meta["body"] == "estimated" and meta["body_model"] == BODY_MODEL
        assert (meta["units"], meta["up_axis"]) == ("cm", "y")
        outside = meta["estimation"]
        assert len(outside["outside_fraction"]) == len(outside["outside_max_mm"]) == 8
        mean = float(np.mean(outside["outside_fraction"]))
        assert outside["mean_outside_fraction"] == pytest.approx(mean, abs=1e-6)
        warned = any("outside the clothing" in m for m in log)
        assert warned == (mean > 0.02), (mean, log)

        # The stored clothing is the capture back in metres, Z-up; the body sits in it.
        from clothlayer import formats

        studio = c.get("/v1/me").json()["studio_id"]
        stored = formats.read_sequence_npz(stored_file(
            renv.runtime.settings, f"sequences/{studio}/{ds['id']}/{seq['id']}.npz"))
        cap = capture["capture"]
        assert_allclose(stored.clothing.vertices, cap.clothing.vertices, atol=1e-4)
        assert stored.body.model == BODY_MODEL and stored.body.pose is not None
        assert np.abs(stored.body.translation[:, :2] - cap.truth.translation[:, :2]).max() < 0.1

        r = c.post("/v1/models/raw/versions", json={"dataset_id": ds["id"], "config": CONFIG})
        assert r.status_code == 202, r.text
        trained = wait_job(c, r.json()["id"], 240)
        assert trained["state"] == "succeeded", trained
        assert trained["result"]["version"] == 1
        r = c.post("/v1/models/raw/versions/1/synthesize",
                   json={"motion": {"sequence_id": seq["id"]}, "shape": {"height": 0.6}})
        assert r.status_code == 200, r.text
        assert r.json()["n_frames"] == 8
        assert c.get(r.json()["downloads"]["npz"]).status_code == 200


def test_unknown_estimation_options_are_refused_before_queueing(
        renv: ServiceEnv, capture: dict[str, Any]) -> None:
    key = renv.new_studio("typos")
    with renv.client(key) as c:
        upload = tus_upload(renv, key, capture["path"])
        ds = c.post("/v1/datasets", json={"name": "raw"}).json()
        item = {"name": "s", "clothing_upload_id": upload, "units": "auto", "up_axis": "auto"}
        for extra, field in (
            ({"estimation": {"init_iterationz": 3}}, "estimation.init_iterationz"),
            ({"estimation": {"track_iterations": 0}}, "estimation.track_iterations"),
            ({"estimation": {"weights": {"outside": 1.0}}}, "estimation.weights"),
            ({"estimation": {"margin": -0.01}}, "estimation.margin"),
            ({"estimation": {"lowpass_frames": 2.5}}, "estimation.lowpass_frames"),
            ({"estimation": {"hand_weight": "fast"}}, "estimation.hand_weight"),
            ({"body_model": "smpl:neutral"}, "body_model"),
        ):
            r = c.post(f"/v1/datasets/{ds['id']}/sequences",
                       json={"sequences": [item], "body_model": BODY_MODEL, **extra})
            assert r.status_code == 422, (extra, r.text)
            assert r.json()["error"] == "invalid_data"
            assert r.json()["detail"]["field"] == field, r.json()
            assert field.split(".")[-1] in json.dumps(r.json()["detail"])
        assert c.get("/v1/jobs").json()["items"] == []  # nothing was queued


def test_estimation_stops_when_cancelled(renv: ServiceEnv, capture: dict[str, Any]) -> None:
    if renv.backend != "sqlite":
        pytest.skip("cancellation is backend-independent; once is enough")
    key = renv.new_studio("cancel")
    with renv.client(key) as c:
        upload = tus_upload(renv, key, capture["path"])
        ds = c.post("/v1/datasets", json={"name": "raw"}).json()
        r = c.post(f"/v1/datasets/{ds['id']}/sequences", json={
            "sequences": [{"name": "s", "clothing_upload_id": upload, "units": "cm",
                           "up_axis": "y"}],
            "body_model": BODY_MODEL,
            "estimation": {**ESTIMATION, "init_iterations": 200, "track_iterations": 50},
        })
        assert r.status_code == 202, r.text
        job_id = r.json()["job"]["id"]
        wait_until(lambda: c.get(f"/v1/jobs/{job_id}").json()["stage"] == "estimating body",
                   60, 0.1, "the estimation stage")
        assert c.post(f"/v1/jobs/{job_id}/cancel").status_code == 200
        job = wait_job(c, job_id, 60)
        assert job["state"] == "cancelled", job
        assert c.get(f"/v1/datasets/{ds['id']}").json()["sequences"] == []
        studio = c.get("/v1/me").json()["studio_id"]
        assert stored_keys(renv.runtime.settings, f"sequences/{studio}") == []
