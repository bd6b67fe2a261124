"""The ``simulate`` job over HTTP with a real worker (issue 5): a tiny skirt (256 cloth vertices,
4 frames) in two materials simulated with newton on the small Anny topology and stored as the
dataset's sequences with their material parameters and simulation report; an exploding
simulation fails the job naming the frame; bad materials and sizes are refused at request time.
One backend (SQLite): the job machinery is the one test_flow checks on both."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from service_env import ServiceEnv, service_env, wait_job

pytestmark = pytest.mark.slow

pytest.importorskip("newton")

TINY: dict[str, Any] = {
    "body_model": "anny:notoes_collapse10pc", "rings": 8, "around": 32,
    "motion": {"frames": 4, "fps": 30, "speed": 1.0}, "substeps": 5, "iterations": 3,
    "preroll_frames": 2,
}


@pytest.fixture(scope="module")
def senv(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceEnv]:
    with service_env("sqlite", tmp_path_factory.mktemp("simulate")) as env:
        env.start_worker()
        yield env


def test_simulated_dataset_is_stored_with_its_materials(senv: ServiceEnv) -> None:
    key = senv.new_studio("sim")
    with senv.client(key) as c:
        r = c.post("/v1/datasets/simulated", json={
            **TINY, "name": "skirts", "materials": ["silk", {"preset": "denim", "density": 0.3}],
        })
        assert r.status_code == 202, r.text
        ds = r.json()["dataset"]
        job = wait_job(c, r.json()["job"]["id"], 120)
        assert job["state"] == "succeeded", job
        assert job["kind"] == "simulate"
        log = [line["message"] for line in c.get(f"/v1/jobs/{job['id']}").json()["log"]]
        assert sum("penetration max" in m and "stretch" in m for m in log) == 2, log

        seqs = c.get(f"/v1/datasets/{ds['id']}").json()["sequences"]
        assert len(seqs) == 2 and all(s["n_frames"] == 4 and s["n_vertices"] == 256
                                      for s in seqs)
        meta = {s["name"]: s["metadata"] for s in seqs}
        denim = meta["skirt_m1_l0.45_w1.6"]
        assert denim["material"]["density"] == 0.3
        assert denim["material"]["stretch_stiffness"] == 2000.0
        assert len(denim["parameters"]["material"]) == 8  # log10 of the 8 parameters
        assert set(denim["fit"]) == {"length", "width"}
        assert denim["simulation"]["stretch_max"] < 3.0

        # The stored sequences train like any others.
        r = c.post("/v1/models/sim/versions", json={
            "dataset_id": ds["id"], "config": {"n_components": 2, "max_iterations": 20}})
        assert r.status_code == 202, r.text
        assert wait_job(c, r.json()["id"], 120)["state"] == "succeeded"


def test_exploding_simulation_fails_the_job_naming_the_frame(senv: ServiceEnv) -> None:
    key = senv.new_studio("boom")
    with senv.client(key) as c:
        # 3 m/s at 1 frame per second: the body jumps 3 m between frames and the cloth tears
        r = c.post("/v1/datasets/simulated", json={
            **TINY, "name": "boom", "materials": ["leather"], "substeps": 1,
            "motion": {"frames": 4, "fps": 1, "speed": 3.0},
        })
        assert r.status_code == 202, r.text
        job = wait_job(c, r.json()["job"]["id"], 120)
        assert job["state"] == "failed", job
        assert job["error"]["type"] == "SimulationExploded"
        assert isinstance(job["error"]["frame"], int) and "diverged" in job["error"]["message"]
        log = [line["message"] for line in c.get(f"/v1/jobs/{job['id']}").json()["log"]]
        assert any(f"exploded at frame {job['error']['frame']}" in m for m in log), log
        ds = r.json()["dataset"]["id"]
        assert c.get(f"/v1/datasets/{ds}").json()["sequences"] == []


@pytest.mark.parametrize("change, field", [
    ({"materials": ["velvet"]}, "materials[0]"),
    ({"materials": ["silk", {"preset": "silk", "density": 50.0}]}, "materials[1].density"),
    ({"materials": [{"stifness": 3.0}]}, "materials[0].stifness"),
    ({"body_model": "anny:nope"}, "body_model"),
])
def test_bad_materials_are_refused_before_queueing(senv: ServiceEnv, change: dict[str, Any],
                                                    field: str) -> None:
    key = senv.new_studio(f"bad-{field}")
    with senv.client(key) as c:
        r = c.post("/v1/datasets/simulated", json={**TINY, "name": "x", **change})
        assert r.status_code == 422, r.text
        assert r.json()["error"] == "invalid_data"
        assert r.json()["detail"]["field"] == field, r.json()
        assert c.get("/v1/datasets").json()["items"] == []
        assert c.get("/v1/jobs").json()["items"] == []


def test_out_of_range_size_is_a_validation_error(senv: ServiceEnv) -> None:
    key = senv.new_studio("sizes")
    with senv.client(key) as c:
        r = c.post("/v1/datasets/simulated", json={**TINY, "name": "x",
                                                    "sizes": [{"length": 2.0, "width": 1.6}]})
        assert r.status_code == 422 and r.json()["error"] == "validation_error"
        assert ["body", "sizes", 0, "length"] == r.json()["detail"][0]["loc"]


def test_a_trousers_request_is_simulated_and_an_unknown_garment_is_refused(
        senv: ServiceEnv) -> None:
    key = senv.new_studio("garments")
    with senv.client(key) as c:
        r = c.post("/v1/datasets/simulated", json={**TINY, "name": "cape", "garment": "cape"})
        assert r.status_code == 422 and r.json()["error"] == "validation_error"
        assert ["body", "garment"] == r.json()["detail"][0]["loc"]
        # a ratio the garment does not have, before anything is queued
        r = c.post("/v1/datasets/simulated", json={**TINY, "name": "x", "garment": "trousers",
                                                    "sizes": [{"sleeve": 0.3}]})
        assert r.status_code == 422 and r.json()["error"] == "invalid_data"
        assert r.json()["detail"]["field"] == "sizes[0].sleeve", r.json()
        assert c.get("/v1/datasets").json()["items"] == []

        r = c.post("/v1/datasets/simulated", json={
            **TINY, "name": "trousers", "garment": "trousers", "substeps": 10,
            "sizes": [{"length": 0.7, "width": 1.4}]})
        assert r.status_code == 202, r.text
        job = wait_job(c, r.json()["job"]["id"], 120)
        assert job["state"] == "succeeded", job
        (seq,) = c.get(f"/v1/datasets/{r.json()['dataset']['id']}").json()["sequences"]
        assert seq["name"] == "trousers_m0_l0.7_w1.4" and seq["n_frames"] == 4
        assert 100 < seq["n_vertices"] < 400
        assert set(seq["metadata"]["fit"]) == {"length", "width"}
        assert seq["metadata"]["simulation"]["penetration_mm_max"] < 5.0
