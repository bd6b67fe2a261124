"""The ``simulate`` job over HTTP with a real worker (issue 5): a tiny skirt (256 cloth vertices,
4 frames) in two materials simulated with newton on the small Anny topology and stored as the
dataset's sequences with their material parameters and simulation report; an exploding
simulation fails the job naming the frame; bad materials and sizes are refused at request time.
The motion may be an uploaded BVH clip (a 40-frame cut of a CMU walk), resampled and windowed;
bad uploads, bad files and windows beyond the clip are refused before anything is queued; a
running simulation is cancelled within its sequence. Several ``motions`` (a walk and a mirrored
BVH window) give a sequence per motion, named and recorded after it. One backend (SQLite):
the job machinery is the one test_flow checks on both."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from service_env import (
    ServiceEnv,
    service_env,
    stored_file,
    stored_keys,
    wait_job,
    wait_until,
)
from test_flow import raw_upload, tus_upload

pytestmark = pytest.mark.slow

pytest.importorskip("newton")

TINY: dict[str, Any] = {
    "body_model": "anny:notoes_collapse10pc", "rings": 8, "around": 32,
    "motion": {"frames": 4, "fps": 30, "speed": 1.0}, "substeps": 5, "iterations": 3,
    "preroll_frames": 2,
}


CMU_WALK = Path(__file__).resolve().parents[2].parent / "shared/data/motion/cmu/scaled_131_01.bvh"


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The CMU walk's first 40 frames (120 fps): 10 frames once resampled to 30 fps."""
    if not CMU_WALK.is_file():
        pytest.skip("the CMU walk clip is not in /work/shared")
    head, _, motion = CMU_WALK.read_text().partition("MOTION")
    lines = motion.strip().splitlines()
    path = tmp_path_factory.mktemp("bvh") / "walk.bvh"
    path.write_text(head + "MOTION\nFrames: 40\n" + lines[1] + "\n" + "\n".join(lines[2:42])
                    + "\n")
    return path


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


def _nothing_stored(c: Any) -> None:
    assert c.get("/v1/datasets").json()["items"] == []
    assert c.get("/v1/jobs").json()["items"] == []


def test_a_bvh_clip_is_resampled_windowed_and_simulated(senv: ServiceEnv, clip: Path) -> None:
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.bvh import read_bvh, resample_motion
    from clothlayer.formats import read_sequence_npz

    key = senv.new_studio("bvh")
    with senv.client(key) as c:
        upload = tus_upload(senv, key, clip)
        motion = {"bvh_upload_id": upload, "fps": 30, "frames": 4, "start_frame": 3,
                  "units": "cm"}
        r = c.post("/v1/datasets/simulated", json={**TINY, "name": "cmu", "motion": motion})
        assert r.status_code == 202, r.text
        ds = r.json()["dataset"]
        job = wait_job(c, r.json()["job"]["id"], 120)
        assert job["state"] == "succeeded", job
        log = [line["message"] for line in c.get(f"/v1/jobs/{job['id']}").json()["log"]]
        assert any("BVH clip 'walk.bvh' from frame 3" in m for m in log), log
        (seq,) = c.get(f"/v1/datasets/{ds['id']}").json()["sequences"]
        assert seq["n_frames"] == 4 and seq["n_vertices"] == 256
        assert seq["metadata"]["motion"] == motion
        studio = c.get("/v1/me").json()["studio_id"]
        stored = read_sequence_npz(stored_file(
            senv.runtime.settings, f"sequences/{studio}/{ds['id']}/{seq['id']}.npz"))
        assert stored.clothing.fps == 30.0 and stored.clothing.n_frames == 4
        # the body is the clip retargeted, resampled from 120 to 30 fps, frames 3-6
        expected = resample_motion(read_bvh(clip, body=load_body_model(
            TINY["body_model"]), units="cm"), 30.0)
        assert stored.body.translation is not None
        np.testing.assert_allclose(stored.body.translation, expected.translation[3:7],
                                   atol=1e-9)

        # windows beyond the clip, and fields of the other kind of motion: refused up front
        for change, field, words in [
            ({"frames": 8}, "motion.frames", "10 frames at 30 fps (40 at its own 120"),
            ({"start_frame": 10}, "motion.start_frame", "10 frames at 30 fps"),
            ({"fps": 120, "frames": 2, "start_frame": 39}, "motion.frames", "40 frames at 120"),
            ({"speed": 1.0}, "motion.speed", "procedural walk"),
        ]:
            r = c.post("/v1/datasets/simulated", json={
                **TINY, "name": "x", "motion": {**motion, **change}})
            assert r.status_code == 422, (change, r.text)
            assert r.json()["error"] == "invalid_data"
            assert r.json()["detail"]["field"] == field, r.json()
            assert words in r.json()["detail"]["message"], r.json()
        r = c.post("/v1/datasets/simulated", json={
            **TINY, "name": "x", "motion": {"frames": 4, "start_frame": 2}})
        assert r.status_code == 422 and r.json()["detail"]["field"] == "motion.start_frame"
        assert [d["name"] for d in c.get("/v1/datasets").json()["items"]] == ["cmu"]
        assert len(c.get("/v1/jobs").json()["items"]) == 1


def test_several_motions_a_walk_and_a_mirrored_bvh_window(senv: ServiceEnv, clip: Path
                                                           ) -> None:
    """``motions``: every material x size x motion, named and recorded per motion; the mirrored
    window is the clip's window reflected left-right (clothlayer.motion.mirror)."""
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.bvh import read_bvh, resample_motion
    from clothlayer.formats import read_sequence_npz
    from clothlayer.motion import mirror

    key = senv.new_studio("motions")
    with senv.client(key) as c:
        upload = tus_upload(senv, key, clip)
        window = {"bvh_upload_id": upload, "fps": 30, "frames": 4, "start_frame": 3,
                  "units": "cm", "mirror": True}
        walk = {"frames": 4, "fps": 30, "speed": 1.0}
        body = {k: v for k, v in TINY.items() if k != "motion"}
        r = c.post("/v1/datasets/simulated", json={**body, "name": "two",
                                                    "motions": [walk, window]})
        assert r.status_code == 202, r.text
        ds = r.json()["dataset"]
        job = wait_job(c, r.json()["job"]["id"], 120)
        assert job["state"] == "succeeded", job
        log = [line["message"] for line in c.get(f"/v1/jobs/{job['id']}").json()["log"]]
        assert any(m.startswith("motion 0 (walk1): 4 frames of a 1 m/s walk") for m in log), log
        assert any(m.startswith("motion 1 (bvh1_mirror): 4 frames of BVH clip 'walk.bvh' "
                                "from frame 3, mirrored") for m in log), log
        seqs = {s["name"]: s for s in c.get(f"/v1/datasets/{ds['id']}").json()["sequences"]}
        assert set(seqs) == {"skirt_m0_l0.45_w1.6_walk1", "skirt_m0_l0.45_w1.6_bvh1_mirror"}
        assert all(s["n_frames"] == 4 and s["n_vertices"] == 256 for s in seqs.values())
        assert seqs["skirt_m0_l0.45_w1.6_walk1"]["metadata"]["motion"] == {**walk,
                                                                          "mirror": False}
        mirrored = seqs["skirt_m0_l0.45_w1.6_bvh1_mirror"]
        assert mirrored["metadata"]["motion"] == window
        studio = c.get("/v1/me").json()["studio_id"]
        stored = read_sequence_npz(stored_file(
            senv.runtime.settings, f"sequences/{studio}/{ds['id']}/{mirrored['id']}.npz"))
        anny = load_body_model(TINY["body_model"])
        clip_motion = resample_motion(read_bvh(clip, body=anny, units="cm"), 30.0)
        pose, translation = clip_motion.pose[3:7], clip_motion.translation[3:7]
        m_pose, m_translation = mirror(anny.joint_names, pose, translation)
        assert stored.body.pose is not None and stored.body.translation is not None
        np.testing.assert_allclose(stored.body.translation, m_translation, atol=1e-9)
        np.testing.assert_allclose(stored.body.pose, m_pose, atol=1e-9)
        # left and right swapped: the walk's sideways path and the left hip's rotation
        left = anny.joint_names.index("upperleg01.L")
        assert np.abs(stored.body.translation[:, 0] - translation[:, 0]).max() > 1e-3
        assert np.abs(stored.body.pose[:, left] - pose[:, left]).max() > 1e-2


def test_bad_bvh_uploads_are_refused_naming_the_field_or_the_line(senv: ServiceEnv,
                                                                  clip: Path) -> None:
    other = senv.new_studio("bvh-other")
    theirs = tus_upload(senv, other, clip)
    key = senv.new_studio("bvh-bad")
    with senv.client(key) as c:
        def post(upload_id: str) -> Any:
            return c.post("/v1/datasets/simulated", json={
                **TINY, "name": "x", "motion": {"bvh_upload_id": upload_id, "frames": 4}})

        for upload_id in ("nope", theirs):  # unknown, or another studio's
            r = post(upload_id)
            assert r.status_code == 404, r.text
            assert r.json()["detail"]["field"] == "motion.bvh_upload_id", r.json()
            assert r.json()["detail"]["value"] == upload_id
        r = c.post("/v1/uploads", headers={"Tus-Resumable": "1.0.0", "Upload-Length": "100"})
        assert r.status_code == 201, r.text
        r = post(r.headers["Location"].rsplit("/", 1)[1])  # not finished
        assert r.status_code == 409, r.text
        assert r.json()["detail"]["field"] == "motion.bvh_upload_id"
        assert "not complete" in r.json()["detail"]["message"]

        text = clip.read_text().replace("OFFSET 0.070429 -0.092715 0.040477",
                                        "OFFSET 0.070429 oops 0.040477")
        r = post(raw_upload(c, "broken.bvh", text.encode()))
        assert r.status_code == 422, r.text
        detail = r.json()["detail"]
        assert r.json()["error"] == "invalid_data" and detail["file"] == "broken.bvh", detail
        assert detail["message"].startswith("line 12: OFFSET") and detail["field"] == "OFFSET"
        r = post(raw_upload(c, "garbage.bvh", b"\x00\x01 not a bvh"))
        assert r.status_code == 422 and r.json()["detail"]["file"] == "garbage.bvh", r.text
        assert "HIERARCHY" in r.json()["detail"]["message"]
        _nothing_stored(c)


def test_a_running_simulation_is_cancelled_within_its_sequence(senv: ServiceEnv) -> None:
    key = senv.new_studio("sim-cancel")
    with senv.client(key) as c:
        # one sequence of 600 frames: a minute or more of simulation, never run to the end
        r = c.post("/v1/datasets/simulated", json={
            **TINY, "name": "long", "motion": {"frames": 600, "fps": 30, "speed": 1.0}})
        assert r.status_code == 202, r.text
        job_id, ds = r.json()["job"]["id"], r.json()["dataset"]["id"]

        def simulating() -> bool:
            job = c.get(f"/v1/jobs/{job_id}").json()
            assert job["state"] in ("queued", "running"), job
            return bool(job["stage"] == "simulating" and job["progress"] > 0)

        wait_until(simulating, 120, 0.1, "frames of the sequence to be simulated")
        assert c.post(f"/v1/jobs/{job_id}/cancel").status_code == 200
        job = wait_job(c, job_id, 30)
        assert job["state"] == "cancelled", job
        assert 0 < job["progress"] < 0.5, job  # stopped within its one sequence
        assert c.get(f"/v1/datasets/{ds}").json()["sequences"] == []
        studio = c.get("/v1/me").json()["studio_id"]
        assert stored_keys(senv.runtime.settings, f"sequences/{studio}") == []
