"""A result downloaded as USD over HTTP (``files/usdc``, and ``files/usd``): the file opens in
usd-core with the result's frames, clothing and body. The result is placed by hand (its rows and
its ``clothing.npz``/``body.npz``, as the synthesis worker leaves them), so no model is trained:
the download path, the conversion and the scoping are what is under test. Both backends."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose
from service_env import ServiceEnv, stored_keys

from clothlayer.sequence import MeshSequence, to_canonical_frame

Usd = pytest.importorskip("pxr.Usd")
from pxr import UsdGeom  # noqa: E402

FRAMES, FPS = 7, 24.0


def _sequences() -> tuple[MeshSequence, MeshSequence]:
    """A swaying band (the 'clothing', with uvs) around a taller one (the 'body'), Z-up."""
    around, rings = 12, 4
    angle = np.linspace(0, 2 * np.pi, around, endpoint=False)
    ring, col = np.meshgrid(np.arange(rings), np.arange(around), indexing="ij")
    rest = np.stack([0.3 * np.cos(angle)[col], 0.2 * np.sin(angle)[col],
                     0.6 + 0.1 * ring], -1).reshape(-1, 3)
    a = (ring[:-1] * around + col[:-1]).ravel()
    b = (ring[:-1] * around + (col[:-1] + 1) % around).ravel()
    faces = np.concatenate([np.stack([a, b, b + around], 1), np.stack([a, b + around, a + around],
                                                                      1)])
    shift = np.stack([np.linspace(0, 0.2, FRAMES), np.zeros(FRAMES), np.zeros(FRAMES)], 1)
    clothing = MeshSequence(rest[None] + shift[:, None], faces, fps=FPS,
                            uvs=np.random.default_rng(0).random((len(rest), 2)),
                            face_uvs=faces.copy())
    body = MeshSequence((rest * [0.5, 0.5, 1.8])[None] + shift[:, None], faces, fps=FPS)
    return clothing, body


def _place_result(env: ServiceEnv, studio_id: str, *, with_body: bool) -> tuple[str, str]:
    """Rows of a model, a version and a result, and the result's files stored through the
    service's storage (folder or S3); returns its id and the key prefix of its files."""
    from app.db import unit_of_work
    from app.files import files_for
    from app.models import ClothingModelRecord, ModelVersion, SynthesisResultRecord, new_id
    from app.services.synthesis import result_key
    from clothlayer.formats import write_sequence

    clothing, body = _sequences()
    with unit_of_work(env.runtime.session_factory) as s:
        model = ClothingModelRecord(studio_id=studio_id, name=f"usd-{new_id()[:8]}")
        s.add(model)
        s.flush()
        version = ModelVersion(studio_id=studio_id, model_id=model.id, number=1,
                               job_id=new_id(), dataset_id=new_id(), dataset_hash="0" * 64,
                               manifest={})
        s.add(version)
        s.flush()
        result = SynthesisResultRecord(studio_id=studio_id, model_version_id=version.id,
                                       job_id=new_id(), n_frames=FRAMES,
                                       n_vertices=clothing.n_vertices, warnings=[])
        s.add(result)
        s.flush()
        keys = {name: result_key(result, name) for name in ("clothing.npz", "body.npz")}
        result_id = result.id
    files = files_for(env.runtime.settings)
    for name, seq in (("clothing.npz", clothing), ("body.npz", body))[:1 + with_body]:
        with files.tmp_dir() as tmp:
            write_sequence(tmp / name, seq)
            files.put(keys[name], tmp / name)
    return result_id, keys["clothing.npz"].rsplit("/", 1)[0]


def _open(data: bytes, path: Path) -> Any:
    path.write_bytes(data)
    stage = Usd.Stage.Open(str(path))
    assert stage is not None
    return stage


def test_result_downloads_as_usdc(env: ServiceEnv, tmp_path: Path) -> None:
    key = env.new_studio(f"usd-{env.backend}")
    other = env.new_studio(f"usd-other-{env.backend}")
    clothing, body = _sequences()
    with env.client(key) as c:
        studio_id = c.get("/v1/me").json()["studio_id"]
        result_id, prefix = _place_result(env, studio_id, with_body=True)

        def stored() -> list[str]:
            return [k.rsplit("/", 1)[1] for k in stored_keys(env.runtime.settings, prefix)]


        r = c.get(f"/v1/results/{result_id}")
        assert r.status_code == 200, r.text
        assert r.json()["downloads"]["usdc"] == f"/v1/results/{result_id}/files/usdc"

        r = c.get(f"/v1/results/{result_id}/files/usdc")
        assert r.status_code == 200, r.text
        assert r.headers["content-type"] == "application/octet-stream"
        assert f'filename="{result_id}-clothing.usdc"' in r.headers["content-disposition"]
        assert r.content[:8] == b"PXR-USDC"
        stage = _open(r.content, tmp_path / "r.usdc")
        assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, FRAMES - 1.0)
        assert stage.GetTimeCodesPerSecond() == FPS and stage.GetFramesPerSecond() == FPS
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
        assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
        for role, seq in (("clothing", clothing), ("body", body)):  # the body rides along
            mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/sequence/{role}"))
            for k in (0, 3, FRAMES - 1):
                points = np.asarray(mesh.GetPointsAttr().Get(Usd.TimeCode(k)), np.float64)
                assert_allclose(to_canonical_frame(points, "m", "y"), seq.vertices[k],
                                atol=1e-4)
        st = UsdGeom.PrimvarsAPI(
            UsdGeom.Mesh(stage.GetPrimAtPath("/sequence/clothing"))).GetPrimvar("st")
        assert st.GetInterpolation() == UsdGeom.Tokens.vertex

        # "usd" is the same file; converted once, kept next to the npz
        again = c.get(f"/v1/results/{result_id}/files/usd")
        assert again.status_code == 200 and again.content == r.content
        assert stored() == [
            "body.npz", "clothing.npz", "clothing.usdc"]

        # a one-mesh format leaves the body out instead of failing
        pc2 = c.get(f"/v1/results/{result_id}/files/pc2")
        assert pc2.status_code == 200, pc2.text
        # the rest mesh the PC2 writer puts beside its temporary file is not left behind
        assert stored() == [
            "body.npz", "clothing.npz", "clothing.pc2", "clothing.usdc"]

        bad = c.get(f"/v1/results/{result_id}/files/usdz")
        assert bad.status_code == 422, bad.text
        detail = bad.json()["detail"]
        assert detail["field"] == "fmt" and detail["value"] == "usdz"
        assert "usdc" in detail["known"] and "usd" in detail["known"]

    with env.client(other) as o:  # another studio's result is not there at all
        assert o.get(f"/v1/results/{result_id}/files/usdc").status_code == 404


def test_result_without_body_has_one_usd_mesh(env: ServiceEnv, tmp_path: Path) -> None:
    key = env.new_studio(f"usd-nobody-{env.backend}")
    with env.client(key) as c:
        studio_id = c.get("/v1/me").json()["studio_id"]
        result_id, _ = _place_result(env, studio_id, with_body=False)
        r = c.get(f"/v1/results/{result_id}/files/usdc")
        assert r.status_code == 200, r.text
        stage = _open(r.content, tmp_path / "c.usdc")
        assert stage.GetPrimAtPath("/sequence/clothing").IsValid()
        assert not stage.GetPrimAtPath("/sequence/body").IsValid()
