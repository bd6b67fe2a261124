"""``GET /v1/body-model`` over HTTP on both backends: the joints of a pose array in order, the
shape parameters with their ranges, the layout, and a 422 naming ``model`` for an unknown one."""

from __future__ import annotations

from service_env import ServiceEnv

from clothlayer.body.anny_rig import JOINT_NAMES, SHAPE_PARAMETERS


def test_body_model_describes_the_pose_and_shape(env: ServiceEnv) -> None:
    key = env.new_studio(f"body-{env.backend}")
    with env.client(key) as c:
        r = c.get("/v1/body-model")
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["name"] == "anny:anny" and body["kind"] == "anny"
        assert body["joint_names"] == list(JOINT_NAMES) and body["joint_names"][0] == "root"
        assert len(body["joint_parents"]) == len(JOINT_NAMES)
        assert body["pose"]["shape"] == ["T", len(JOINT_NAMES), 3]
        assert body["pose"]["representation"] == "rotation_vector"
        assert body["translation"]["shape"] == ["T", 3]
        assert body["frame"] == {"units": "m", "up_axis": "z", "facing": "-y"}
        shapes = {s["name"]: s for s in body["shape_parameters"]}
        assert list(shapes) == [p.name for p in SHAPE_PARAMETERS]
        assert shapes["height"]["min"] == 0.0 and shapes["height"]["max"] == 1.0
        assert shapes["height"]["default"] == 0.5
        assert "anny:notoes_collapse10pc" in [f"anny:{t}" for t in body["topologies"]]

        small = c.get("/v1/body-model", params={"model": "anny:notoes_collapse10pc"})
        assert small.status_code == 200, small.text
        assert small.json()["topology"] == "notoes_collapse10pc"
        assert small.json()["joint_names"] == body["joint_names"]

        for bad in ("smpl:neutral", "anny:nope"):
            r = c.get("/v1/body-model", params={"model": bad})
            assert r.status_code == 422, r.text
            detail = r.json()["detail"]
            assert detail["field"] == "model" and detail["value"] == bad
            assert "anny:anny" in detail["known"]
    with env.client() as anonymous:
        assert anonymous.get("/v1/body-model").status_code == 401
