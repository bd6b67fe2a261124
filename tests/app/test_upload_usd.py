"""A USD mesh cache as a sequence upload, over HTTP with a real worker on both backends: the
clothing is found by its suffix, converted by the stage's metadata and ingested against its
body; a USD with no time-sampled mesh is a 422 naming the file and ``points``, storing nothing.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from service_env import ServiceEnv, service_env, wait_job
from test_bad_inputs import FRAMES, _person, _skirt, body_npz
from test_flow import raw_upload

from clothlayer.sequence import MeshSequence

pytest.importorskip("pxr")

STATIC_USDA = b"""#usda 1.0

def Mesh "skirt"
{
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0, 1, 2]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
}
"""


@pytest.fixture(scope="module", params=["postgres", "sqlite"])
def uenv(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
         ) -> Iterator[ServiceEnv]:
    with service_env(request.param, tmp_path_factory.mktemp(f"usd-{request.param}")) as env:
        env.start_worker()
        yield env


def _skirt_usdc(path: Path) -> MeshSequence:
    """The corpus' skirt on its box person, written as a metres, Y-up USD mesh cache."""
    from clothlayer.formats.usd import write_usd

    skirt, faces = _skirt(_person())
    seq = MeshSequence(skirt, faces, fps=30.0)
    write_usd(path, seq)
    return seq


def test_usd_clothing_upload_is_ingested(uenv: ServiceEnv, tmp_path: Path) -> None:
    seq = _skirt_usdc(tmp_path / "skirt.usdc")
    key = uenv.new_studio("usd-upload")
    with uenv.client(key) as c:
        ds = c.post("/v1/datasets", json={"name": "usd"}).json()["id"]
        cloth = raw_upload(c, "take_01.usdc", (tmp_path / "skirt.usdc").read_bytes())
        body = raw_upload(c, "body.npz", body_npz(_person()))
        r = c.post(f"/v1/datasets/{ds}/sequences", json={"sequences": [
            {"name": "take_01", "clothing_upload_id": cloth, "body_upload_id": body}]})
        assert r.status_code == 201, r.text
        job = c.get(f"/v1/jobs/{r.json()['job']['id']}").json()
        assert job["state"] == "succeeded", job
        # the stage said metres, Y-up: converted on reading, so the library's frame is found
        assert any("units 'm' and up axis 'z'" in line["message"] for line in job["log"]), \
            job["log"]
        [stored] = c.get(f"/v1/datasets/{ds}").json()["sequences"]
        assert (stored["n_frames"], stored["n_vertices"]) == (FRAMES, seq.n_vertices)

        from app.repositories import datasets as repo
        from app.repositories.scope import Scope
        from app.services.datasets import canonical_path
        from clothlayer.formats import read_sequence_npz

        studio = c.get("/v1/me").json()["studio_id"]
        with uenv.runtime.session_factory() as session:
            row = repo.get_sequence(session, Scope(studio), stored["id"])
            assert row is not None
            path = canonical_path(uenv.runtime.settings, row)
        np.testing.assert_allclose(read_sequence_npz(path).clothing.vertices, seq.vertices,
                                   atol=1e-4)


def test_usd_without_time_samples_is_refused_by_name(uenv: ServiceEnv) -> None:
    key = uenv.new_studio("usd-static")
    with uenv.client(key) as c:
        ds = c.post("/v1/datasets", json={"name": "usd"}).json()["id"]
        cloth = raw_upload(c, "static.usda", STATIC_USDA)
        body = raw_upload(c, "body.npz", body_npz(_person()))
        r = c.post(f"/v1/datasets/{ds}/sequences", json={"sequences": [
            {"name": "s", "clothing_upload_id": cloth, "body_upload_id": body}]})
        assert r.status_code in (422, 202), r.text  # 202: the job outlived the sync wait
        if r.status_code == 202:
            job = wait_job(c, r.json()["job"]["id"], 60)
            assert job["state"] == "failed"
            text = str(job["error"])
        else:
            assert r.json()["error"] == "invalid_data"
            text = str(r.json()["detail"])
        assert "static.usda" in text and "points" in text and "time-sampled" in text
        assert str(uenv.tmp) not in text  # the upload's name, never a path on the server
        assert c.get(f"/v1/datasets/{ds}").json()["sequences"] == []
