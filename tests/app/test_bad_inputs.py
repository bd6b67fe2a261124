"""The bad-input corpus (issue 19): malformed requests across uploads, datasets, ingest, training,
synthesis, simulation, aliases, keys and paging, each refused with a 4xx (or, for what only ingest
can see, a failed job naming the file and the frame), an error naming what was wrong, and nothing
stored — checked through the listings and the data folders. One service (and one worker, for the
ingest cases) per backend; no case trains or simulates anything.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import tarfile
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np
import pytest
from service_env import ServiceEnv, service_env, wait_job
from test_flow import TUS, raw_upload

FRAMES = 6


# --- data: a box person (metres, Z-up) and a skirt on it, written without the body model ------

def _person() -> np.ndarray:
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.225, -0.15, 0.0], [0.225, 0.15, 1.75], size=(300, 3))
    walk = np.stack([np.zeros(FRAMES), np.linspace(0, 0.5, FRAMES), np.zeros(FRAMES)], 1)
    return pts[None] + walk[:, None]


def _skirt(body: np.ndarray, rings: int = 6, around: int = 24) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0, 2 * np.pi, around, endpoint=False)
    z = np.linspace(1.0, 0.55, rings)
    grow = 1 + 0.6 * (1.0 - z) / 0.45
    ring = np.stack([np.cos(t) * 0.23, np.sin(t) * 0.16, np.zeros_like(t)], 1)
    band = (ring[None] * np.stack([grow, grow, np.zeros_like(grow)], 1)[:, None]
            + np.stack([np.zeros_like(z), np.zeros_like(z), z], 1)[:, None]).reshape(-1, 3)
    faces = []
    for r in range(rings - 1):
        for a in range(around):
            i, j = r * around + a, r * around + (a + 1) % around
            faces += [[i, j, i + around], [j, j + around, i + around]]
    centre = body.mean(axis=1, keepdims=True) * [1, 1, 0]
    return band[None] + centre, np.asarray(faces)


def _obj(vertices: np.ndarray, faces: np.ndarray) -> str:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces.tolist()]
    return "\n".join(lines) + "\n"


def obj_zip(frames: np.ndarray, faces: np.ndarray, *, nan_frame: int | None = None,
            drop_face_frame: int | None = None) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for t, v in enumerate(frames):
            v = v.copy()
            f = faces
            if t == nan_frame:
                v[3] = np.nan
            if t == drop_face_frame:
                f = faces[:-1]
                v = v[:-1] if len(np.unique(f)) < len(v) else v
            z.writestr(f"frame_{t:04d}.obj", _obj(v, f))
    return buf.getvalue()


def y_up(v: np.ndarray) -> np.ndarray:
    """Canonical Z-up -> the same data as a Y-up file (inverse of to_canonical_frame)."""
    return np.stack([v[..., 0], v[..., 2], -v[..., 1]], -1)


def body_npz(vertices: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, vertices=vertices, model=np.array("anny:anny"))
    return buf.getvalue()


def zip_bomb() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("frame_0000.obj", b"\0" * (64 * 2**20))
    return buf.getvalue()


def traversal_zip(frames: np.ndarray, faces: np.ndarray) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("frame_0000.obj", _obj(frames[0], faces))
        z.writestr("../../etc/frame_0001.obj", _obj(frames[1], faces))
    return buf.getvalue()


def symlink_tar(frames: np.ndarray, faces: np.ndarray) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        data = _obj(frames[0], faces).encode()
        info = tarfile.TarInfo("frame_0000.obj")
        info.size = len(data)
        tar.addfile(info, io.BytesIO(data))
        link = tarfile.TarInfo("frame_0001.obj")
        link.type, link.linkname = tarfile.SYMTYPE, "/etc/passwd"
        tar.addfile(link)
    return buf.getvalue()


def bundle_zip(clothing: bytes, body: bytes, units: str = "m", manifest: str | None = None
               ) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("dataset.json", manifest if manifest is not None else json.dumps({
            "format": "clothlayer-dataset", "version": 1, "sequences": [{
                "name": "walk", "clothing": "walk.zip", "body": "walk_body.npz",
                "units": units, "up_axis": "z", "fps": 30}]}))
        z.writestr("walk.zip", clothing)
        z.writestr("walk_body.npz", body)
    return buf.getvalue()


# --- the service ------------------------------------------------------------------------------

@dataclass
class World:
    """One backend's service, a studio to attack from and another studio's things."""

    env: ServiceEnv
    key: str
    other_key: str
    dataset: str
    other: dict[str, str] = field(default_factory=dict)
    files: dict[str, bytes] = field(default_factory=dict)
    http: httpx.Client | None = None  # the attacker's, kept alive across cases

    def client(self, key: str | None = None) -> contextlib.AbstractContextManager[httpx.Client]:
        if key is None:
            if self.http is None:
                self.http = self.env.client(self.key)
            return contextlib.nullcontext(self.http)
        return self.env.client(key)

    def upload(self, name: str, data: bytes, key: str | None = None) -> str:
        with self.client(key) as c:
            return raw_upload(c, name, data)


@pytest.fixture(scope="module", params=["postgres", "sqlite"])
def world(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
          ) -> Iterator[World]:
    with service_env(request.param, tmp_path_factory.mktemp(f"bad-{request.param}")) as env:
        env.start_worker()
        key, other_key = env.new_studio("attacker"), env.new_studio("victim")
        body = _person()
        skirt, faces = _skirt(body)
        files = {"body": body_npz(body), "skirt": obj_zip(skirt, faces),
                 "skirt_km": obj_zip(skirt * 1000, faces),
                 "skirt_yup": obj_zip(y_up(skirt), faces),
                 "skirt_nan": obj_zip(skirt, faces, nan_frame=3),
                 "skirt_topology": obj_zip(skirt, faces, drop_face_frame=2),
                 "person_yup_cm": obj_zip(y_up(body) * 100, np.array([[0, 1, 2]])),
                 "bomb": zip_bomb(), "traversal": traversal_zip(skirt, faces),
                 "symlink": symlink_tar(skirt, faces)}
        with env.client(key) as c:
            dataset = c.post("/v1/datasets", json={"name": "target"}).json()["id"]
        w = World(env, key, other_key, dataset, files=files)
        with env.client(other_key) as c:
            w.other["dataset"] = c.post("/v1/datasets", json={"name": "theirs"}).json()["id"]
            w.other["upload"] = raw_upload(c, "theirs.zip", files["skirt"])
            w.other["job"] = c.post("/v1/jobs", json={"kind": "noop"}).json()["id"]
            w.other["key"] = c.get("/v1/keys").json()[0]["id"]
            w.other["studio"] = c.get("/v1/me").json()["studio_id"]
        yield w
        if w.http is not None:
            w.http.close()


def snapshot(w: World) -> dict[str, Any]:
    """What a refused request must leave unchanged: listings and every data file."""
    settings = w.env.runtime.settings
    with w.client() as c:
        datasets = c.get("/v1/datasets").json()["items"]
        jobs = c.get("/v1/jobs", params={"limit": 1000}).json()["items"]
        models = c.get("/v1/models").json()["items"]
        keys = c.get("/v1/keys").json()
    files = sorted(str(p) for root in (settings.data_dir, settings.resolved_store_dir)
                   for p in root.rglob("*")
                   if p.is_file() and p.suffix not in (".sqlite", ".sqlite-journal")
                   and not p.name.endswith(("-wal", "-shm")))
    return {
        "datasets": sorted((d["name"], len(d["sequences"])) for d in datasets),
        "jobs": sorted(j["id"] for j in jobs),
        "models": sorted((m["name"], tuple(m["versions"]), tuple(m["aliases"].items()))
                         for m in models),
        "keys": sorted((k["id"], k["revoked_at"]) for k in keys),
        "files": files,
    }


# --- the cases --------------------------------------------------------------------------------

Call = Callable[[World], httpx.Response]


@dataclass
class Case:
    id: str
    call: Call
    status: int
    names: tuple[str, ...]  # each must appear in the error body (field, value, file, frame)
    setup: Callable[[World], dict[str, Any]] | None = None
    ingest_job: bool = False  # a failed job naming file and frame is the expected outcome


def post(path: str, body: Any, **kw: Any) -> Call:
    def call(w: World) -> httpx.Response:
        with w.client(kw.get("key")) as c:
            return c.post(path.format(**_ids(w)), json=body(w) if callable(body) else body)
    return call


def raw(method: str, path: str, content: bytes, headers: dict[str, str] | None = None) -> Call:
    def call(w: World) -> httpx.Response:
        with w.client() as c:
            return c.request(method, path.format(**_ids(w)), content=content,
                             headers={"Content-Type": "application/json", **(headers or {})})
    return call


def get(path: str, params: dict[str, Any] | None = None) -> Call:
    def call(w: World) -> httpx.Response:
        with w.client() as c:
            return c.get(path.format(**_ids(w)), params=params)
    return call


def _ids(w: World) -> dict[str, str]:
    return {"dataset": w.dataset, **{f"other_{k}": v for k, v in w.other.items()},
            **w.__dict__.get("case", {})}


def tus(method: str, path: str, headers: dict[str, str], content: bytes = b"",
        upload: bytes | None = None) -> Call:
    """A tus request; ``upload``: first create an upload of that length (path gets ``{id}``)."""
    def call(w: World) -> httpx.Response:
        with w.client() as c:
            target = path
            if "{id}" in path:
                target = path.format(id=w.__dict__["case"]["upload"])
            return c.request(method, target, headers=headers, content=content)
    return call


def half_upload(w: World) -> dict[str, Any]:
    with w.client() as c:
        r = c.post("/v1/uploads", headers={**TUS, "Upload-Length": "10"})
        assert r.status_code == 201
        uid = r.headers["Location"].rsplit("/", 1)[1]
        r = c.patch(f"/v1/uploads/{uid}", content=b"12345", headers={
            **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"})
        assert r.status_code == 204
    return {"upload": uid}


def uploads(**named: str) -> Callable[[World], dict[str, Any]]:
    """Setup: upload files of the world (``skirt="walk.zip"``...) as ``{name}`` ids."""
    def setup(w: World) -> dict[str, Any]:
        out = {}
        for file, filename in named.items():
            kind = file.split("__")[0]
            out[file] = w.upload(filename, w.files[kind] if kind in w.files else
                                 _extra(w, kind))
        return out
    return setup


def tiny_bvh(frames: int = 12) -> bytes:
    """A two-joint BVH clip at 120 fps: ``frames`` // 4 frames once resampled to 30 fps."""
    head = ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition "
            "Zposition Zrotation Xrotation Yrotation\n  JOINT LeftUpLeg\n  {\n    OFFSET 10 0 "
            "0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n      "
            "OFFSET 0 -40 0\n    }\n  }\n}\nMOTION\n")
    rows = "\n".join(f"0 90 {t} 0 0 0 0 {t} 0" for t in range(frames))
    return (head + f"Frames: {frames}\nFrame Time: 0.00833333\n{rows}\n").encode()


def _extra(w: World, kind: str) -> bytes:
    body = _person()
    skirt, faces = _skirt(body)
    if kind == "bundle_mm":  # metre clothing declared mm in the manifest
        return bundle_zip(w.files["skirt"], w.files["body"], units="mm")
    if kind == "bundle_badjson":
        return bundle_zip(w.files["skirt"], w.files["body"], manifest='{"format": ')
    if kind == "bvh":
        return tiny_bvh()
    if kind == "garbage":
        return b"this is not a zip archive at all" * 10
    if kind == "truncated":
        return w.files["skirt"][: len(w.files["skirt"]) // 2]
    raise KeyError(kind)


def seq(clothing: str, body: str | None = "body", **extra: Any) -> Callable[[World], Any]:
    def body_fn(w: World) -> dict[str, Any]:
        ids = w.__dict__["case"]
        item: dict[str, Any] = {"name": "s", "clothing_upload_id": ids[clothing], **extra}
        if body is not None:
            item["body_upload_id"] = ids[body]
        return {"sequences": [item]}
    return body_fn


def ingest(clothing: str, body: str | None = "body", **extra: Any) -> Call:
    return post("/v1/datasets/{dataset}/sequences", seq(clothing, body, **extra))


GOOD_SEQ = {"name": "s", "clothing_upload_id": "x", "body_upload_id": "y"}
MOTION = {"arrays": {"pose": [[[0.0, 0.0, 0.0]]] * 2, "translation": [[0.0, 0.0, 0.0]] * 2}}
SYNTH = "/v1/models/skirt/versions/1/synthesize"
SIM = "/v1/datasets/simulated"


def synth(**changes: Any) -> dict[str, Any]:
    return {"motion": MOTION, **changes}


def pose(value: Any) -> dict[str, Any]:
    return {"motion": {"arrays": {"pose": value, "translation": [[0.0, 0.0, 0.0]] * 2}}}


CASES: list[Case] = [
    # --- uploads (tus) ---
    Case("tus-no-version", tus("POST", "/v1/uploads", {"Upload-Length": "5"}), 412,
         ("Tus-Resumable",)),
    Case("tus-negative-length", tus("POST", "/v1/uploads", {**TUS, "Upload-Length": "-1"}), 400,
         ("Upload-Length",)),
    Case("tus-length-not-a-number",
         tus("POST", "/v1/uploads", {**TUS, "Upload-Length": "1e3"}), 400, ("Upload-Length",)),
    Case("tus-length-over-limit",
         tus("POST", "/v1/uploads", {**TUS, "Upload-Length": str(2**70)}), 413,
         ("Upload-Length",)),
    Case("tus-metadata-not-base64", tus("POST", "/v1/uploads", {
        **TUS, "Upload-Length": "5", "Upload-Metadata": "filename %%%"}), 400,
        ("Upload-Metadata", "filename")),
    Case("tus-metadata-nul", tus("POST", "/v1/uploads", {
        **TUS, "Upload-Length": "5",
        "Upload-Metadata": "filename " + base64.b64encode(b"a\0b.zip").decode()}), 400,
        ("Upload-Metadata", "filename")),
    Case("tus-creation-body-longer-than-length", tus("POST", "/v1/uploads", {
        **TUS, "Upload-Length": "4", "Content-Type": "application/offset+octet-stream"},
        content=b"0123456789"), 413, ("Upload-Length",)),
    Case("tus-patch-wrong-offset", tus("PATCH", "/v1/uploads/{id}", {
        **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"},
        content=b"abc"), 409, ("Upload-Offset", "5"), setup=half_upload),
    Case("tus-patch-wrong-content-type", tus("PATCH", "/v1/uploads/{id}", {
        **TUS, "Upload-Offset": "5", "Content-Type": "application/json"}, content=b"abc"), 415,
        ("Content-Type",), setup=half_upload),
    Case("tus-patch-checksum-mismatch", tus("PATCH", "/v1/uploads/{id}", {
        **TUS, "Upload-Offset": "5", "Content-Type": "application/offset+octet-stream",
        "Upload-Checksum": "sha256 " + base64.b64encode(b"\0" * 32).decode()},
        content=b"abcde"), 460, ("Upload-Checksum", "offset 5"), setup=half_upload),
    Case("tus-patch-past-length", tus("PATCH", "/v1/uploads/{id}", {
        **TUS, "Upload-Offset": "5", "Content-Type": "application/offset+octet-stream"},
        content=b"0123456789"), 413, ("Upload-Length",), setup=half_upload),
    Case("tus-patch-checksum-md5", tus("PATCH", "/v1/uploads/{id}", {
        **TUS, "Upload-Offset": "5", "Content-Type": "application/offset+octet-stream",
        "Upload-Checksum": "md5 AAAA"}, content=b"abcde"), 400, ("md5",), setup=half_upload),
    Case("tus-patch-offset-not-a-number", tus("PATCH", "/v1/uploads/{id}", {
        **TUS, "Upload-Offset": "five", "Content-Type": "application/offset+octet-stream"},
        content=b"abcde"), 400, ("Upload-Offset", "five"), setup=half_upload),
    Case("tus-head-foreign-upload", get("/v1/uploads/{other_upload}"), 404, ("{other_upload}",)),
    # --- datasets ---
    Case("dataset-name-traversal", post("/v1/datasets", {"name": "../etc"}), 422, ("name",)),
    Case("dataset-unknown-field", post("/v1/datasets", {"name": "x", "colour": "red"}), 422,
         ("colour",)),
    Case("dataset-name-too-long", post("/v1/datasets", {"name": "a" * 200}), 422, ("name",)),
    Case("dataset-name-a-number", post("/v1/datasets", {"name": 7}), 422, ("name",)),
    Case("dataset-description-nan", raw("POST", "/v1/datasets",
                                        b'{"name": "x", "description": NaN}'), 422,
         ("description", "finite")),
    Case("dataset-description-lone-surrogate", raw("POST", "/v1/datasets",
                                                   b'{"name": "x", "description": "a\\ud800"}'),
         422, ("description", "Unicode")),
    Case("dataset-description-nul", raw("POST", "/v1/datasets",
                                        b'{"name": "x", "description": "a\\u0000b"}'),
         422, ("description", "NUL")),
    Case("dataset-id-nul", get("/v1/datasets/a%00b"), 404, ("not_found",)),
    Case("jobs-kind-nul", get("/v1/jobs", {"kind": "a\x00b"}), 422, ("kind",)),
    Case("dataset-duplicate-name", post("/v1/datasets", {"name": "target"}), 409, ("target",)),
    Case("dataset-foreign-id", get("/v1/datasets/{other_dataset}"), 404, ("{other_dataset}",)),
    Case("dataset-body-not-utf8", raw("POST", "/v1/datasets", b'{"name": "caf\xe9"}'), 422,
         ("UTF-8",)),
    Case("dataset-body-malformed", raw("POST", "/v1/datasets", b'{"name": "x",'), 422,
         ("JSON",)),
    Case("dataset-body-a-list", post("/v1/datasets", ["x"]), 422, ("body",)),
    Case("dataset-body-deeply-nested", raw("POST", "/v1/datasets", b"[" * 100_000), 422,
         ("nested",)),
    # --- ingest, refused at request time ---
    Case("ingest-no-sequences", post("/v1/datasets/{dataset}/sequences", {"sequences": []}),
         422, ("sequences",)),
    Case("ingest-foreign-dataset", post("/v1/datasets/{other_dataset}/sequences", lambda w: {
        "sequences": [{"name": "s", "clothing_upload_id": w.other["upload"],
                       "body_upload_id": w.other["upload"]}]}), 404, ("{other_dataset}",)),
    Case("ingest-foreign-upload", post("/v1/datasets/{dataset}/sequences", lambda w: {
        "sequences": [{"name": "s", "clothing_upload_id": w.other["upload"],
                       "body_upload_id": w.other["upload"]}]}), 404, ("{other_upload}",)),
    Case("ingest-unknown-upload", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{**GOOD_SEQ, "clothing_upload_id": "nope"}]}), 404, ("nope",)),
    Case("ingest-unfinished-upload", post("/v1/datasets/{dataset}/sequences", lambda w: {
        "sequences": [{"name": "s", "clothing_upload_id": w.__dict__["case"]["upload"]}]}),
        409, ("not complete", "5/10"), setup=half_upload),
    Case("ingest-parameter-nan", raw("POST", "/v1/datasets/{dataset}/sequences",
                                     b'{"sequences": [{"name": "s", "clothing_upload_id": "x",'
                                     b' "parameters": {"fit": NaN}}]}'), 422, ("fit", "finite")),
    Case("ingest-parameter-huge", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{**GOOD_SEQ, "parameters": {"fit": 1e12}}]}), 422, ("fit",)),
    Case("ingest-fps-zero", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{**GOOD_SEQ, "fps": 0}]}), 422, ("fps",)),
    Case("ingest-fps-huge", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{**GOOD_SEQ, "fps": 1e9}]}), 422, ("fps",)),
    Case("ingest-units-inch", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{**GOOD_SEQ, "units": "inch"}]}), 422, ("units",)),
    Case("ingest-up-axis-x", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{**GOOD_SEQ, "up_axis": "x"}]}), 422, ("up_axis",)),
    Case("ingest-format-rar", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{**GOOD_SEQ, "format": "rar"}]}), 422, ("format",)),
    Case("ingest-duplicate-names", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [GOOD_SEQ, GOOD_SEQ]}), 409, ("already used", "s")),
    Case("ingest-unknown-estimation-option", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{"name": "s", "clothing_upload_id": "x"}],
        "estimation": {"init_iterationz": 3}}), 422, ("estimation.init_iterationz",)),
    Case("ingest-unknown-body-model", post("/v1/datasets/{dataset}/sequences", {
        "sequences": [{"name": "s", "clothing_upload_id": "x"}], "body_model": "smpl:x"}), 422,
        ("body_model",)),
    Case("bundle-foreign-upload", post("/v1/datasets/{dataset}/bundle", lambda w: {
        "upload_id": w.other["upload"]}), 404, ("{other_upload}",)),
    Case("bundle-unknown-field", post("/v1/datasets/{dataset}/bundle", {
        "upload_id": "x", "units": "mm"}), 422, ("units",)),
    # --- ingest: what only reading the files can see (a failed job naming file and frame) ---
    Case("ingest-zip-bomb", ingest("bomb"), 422, ("bomb.zip", "frame_0000.obj"),
         setup=uploads(bomb="bomb.zip", body="body.npz"), ingest_job=True),
    Case("ingest-zip-path-traversal", ingest("traversal"), 422, ("evil.zip", ".."),
         setup=uploads(traversal="evil.zip", body="body.npz"), ingest_job=True),
    Case("ingest-tar-symlink", ingest("symlink", format="tar"), 422,
         ("links.tar", "frame_0001.obj", "link"),
         setup=uploads(symlink="links.tar", body="body.npz"), ingest_job=True),
    Case("ingest-truncated-zip", ingest("truncated"), 422, ("cut.zip",),
         setup=uploads(truncated="cut.zip", body="body.npz"), ingest_job=True),
    Case("ingest-not-an-archive", ingest("garbage"), 422, ("notes.zip",),
         setup=uploads(garbage="notes.zip", body="body.npz"), ingest_job=True),
    Case("ingest-unknown-extension", ingest("skirt"), 422, ("skirt.rar", "format"),
         setup=uploads(skirt="skirt.rar", body="body.npz"), ingest_job=True),
    Case("ingest-nan-vertex", ingest("skirt_nan"), 422, ("skirt.zip/frame_0003.obj",),
         setup=uploads(skirt_nan="skirt.zip", body="body.npz"), ingest_job=True),
    Case("ingest-topology-change", ingest("skirt_topology"), 422, ("skirt.zip", '"frame": 2'),
         setup=uploads(skirt_topology="skirt.zip", body="body.npz"), ingest_job=True),
    Case("ingest-km-skirt-declared-m", ingest("skirt_km", units="m", up_axis="z"), 422,
         ("skirt.zip", '"field": "units"', '"frame"'),
         setup=uploads(skirt_km="skirt.zip", body="body.npz"), ingest_job=True),
    Case("ingest-metre-skirt-declared-mm", ingest("skirt", units="mm"), 422,
         ("skirt.zip", '"field": "units"', "'mm'"),
         setup=uploads(skirt="skirt.zip", body="body.npz"), ingest_job=True),
    Case("ingest-metre-skirt-declared-cm", ingest("skirt", units="cm"), 422,
         ("skirt.zip", '"field": "units"', "'cm'"),
         setup=uploads(skirt="skirt.zip", body="body.npz"), ingest_job=True),
    Case("ingest-y-up-skirt-declared-z", ingest("skirt_yup", up_axis="z"), 422,
         ("skirt.zip", '"field": "up_axis"', '"frame"'),
         setup=uploads(skirt_yup="skirt.zip", body="body.npz"), ingest_job=True),
    # a raw capture's body is estimated (minutes): 202 at once, then the job fails reading
    Case("ingest-capture-cm-declared-m", ingest("person_yup_cm", body=None, units="m"), 202,
         ("take.zip", '"field": "units"', '"frame": 0'),
         setup=uploads(person_yup_cm="take.zip"), ingest_job=True),
    Case("ingest-capture-y-up-declared-z", ingest("person_yup_cm", body=None, up_axis="z"), 202,
         ("take.zip", '"field": "up_axis"', '"frame"'),
         setup=uploads(person_yup_cm="take.zip"), ingest_job=True),
    Case("bundle-metre-skirt-declared-mm", post("/v1/datasets/{dataset}/bundle", lambda w: {
        "upload_id": w.__dict__["case"]["bundle_mm"]}), 422,
        ("studio-bundle.zip/walk.zip", "sequences[0].units", '"frame"'),
        setup=uploads(bundle_mm="studio-bundle.zip"), ingest_job=True),
    Case("bundle-manifest-not-json", post("/v1/datasets/{dataset}/bundle", lambda w: {
        "upload_id": w.__dict__["case"]["bundle_badjson"]}), 422,
        ("broken.zip/dataset.json", "line"),
        setup=uploads(bundle_badjson="broken.zip"), ingest_job=True),
    # --- training ---
    Case("train-n-components-huge", post("/v1/models/m/versions", {
        "dataset_id": "x", "config": {"n_components": 10**12}}), 422, ("n_components",)),
    Case("train-n-components-float", post("/v1/models/m/versions", {
        "dataset_id": "x", "config": {"n_components": 1e12}}), 422, ("n_components",)),
    Case("train-noise-nan", raw("POST", "/v1/models/m/versions",
                                b'{"dataset_id": "x", "config": {"parameter_noise": NaN}}'),
         422, ("parameter_noise", "finite")),
    Case("train-unknown-option", post("/v1/models/m/versions", {
        "dataset_id": "x", "config": {"n_componentz": 3}}), 422, ("n_componentz",)),
    Case("train-no-hidden-layers", post("/v1/models/m/versions", {
        "dataset_id": "x", "config": {"hidden_units": []}}), 422, ("hidden_units",)),
    Case("train-validation-fraction-one", post("/v1/models/m/versions", {
        "dataset_id": "x", "config": {"validation_fraction": 1.0}}), 422,
        ("validation_fraction",)),
    Case("train-foreign-dataset", post("/v1/models/m/versions", lambda w: {
        "dataset_id": w.other["dataset"]}), 404, ("{other_dataset}",)),
    Case("train-bad-model-name", post("/v1/models/bad%20name!/versions", lambda w: {
        "dataset_id": w.dataset}), 422, ("model name",)),
    # --- synthesis ---
    Case("synth-pose-nan", raw("POST", SYNTH, b'{"motion": {"arrays": {"pose": [[[NaN, 0, 0]]],'
                                              b' "translation": [[0, 0, 0]]}}}'), 422,
         ("pose", "finite")),
    Case("synth-shape-infinity", raw("POST", SYNTH, b'{"shape": {"height": Infinity}, '
                                                    b'"motion": {"sequence_id": "x"}}'), 422,
         ("height", "finite")),
    Case("synth-ragged-pose", post(SYNTH, pose([[[0, 0, 0], [0, 0, 0]], [[0, 0, 0]]])), 422,
         ("pose", "frame 1")),
    Case("synth-rotation-of-two", post(SYNTH, pose([[[0, 0]], [[0, 0]]])), 422, ("pose",)),
    Case("synth-pose-1e300", post(SYNTH, pose([[[1e300, 0, 0]], [[0, 0, 0]]])), 422, ("pose",)),
    Case("synth-translation-huge", post(SYNTH, {"motion": {"arrays": {
        "pose": [[[0, 0, 0]]], "translation": [[1e9, 0, 0]]}}}), 422, ("translation",)),
    Case("synth-pose-translation-frames-differ", post(SYNTH, {"motion": {"arrays": {
        "pose": [[[0, 0, 0]]] * 3, "translation": [[0, 0, 0]] * 2}}}), 422,
        ("translation", "3")),
    Case("synth-pose-strings", post(SYNTH, pose([[["a", "b", "c"]]])), 422, ("pose",)),
    Case("synth-shape-out-of-range", post(SYNTH, synth(shape={"height": 5.0})), 422,
         ("height",)),
    Case("synth-unknown-model", post(SYNTH, synth()), 404, ("skirt",)),
    Case("synth-empty-pose", post(SYNTH, pose([])), 422, ("pose",)),
    # a procedural walk (issue 23): every option bounded, unknown ones refused by name
    Case("synth-walk-speed-negative", post(SYNTH, {"motion": {"walk": {"speed": -1.0}}}), 422,
         ("walk", "speed")),
    Case("synth-walk-unknown-option", post(SYNTH, {"motion": {"walk": {"stride": 0.8}}}), 422,
         ("walk", "stride")),
    Case("synth-walk-no-frames", post(SYNTH, {"motion": {"walk": {"frames": 0}}}), 422,
         ("walk", "frames")),
    Case("synth-walk-frames-huge", post(SYNTH, {"motion": {"walk": {"frames": 10**6}}}), 422,
         ("walk", "frames")),
    Case("synth-walk-cadence-text", post(SYNTH, {"motion": {"walk": {"cadence": "fast"}}}), 422,
         ("walk", "cadence")),
    Case("synth-walk-turn-rate-huge", post(SYNTH, {"motion": {"walk": {"turn_rate": 100}}}),
         422, ("walk", "turn_rate")),
    # --- simulation ---
    Case("sim-shape-nan", raw("POST", SIM, b'{"name": "sim", "shape": {"height": NaN}}'), 422,
         ("height", "finite")),
    Case("sim-density-nan", raw("POST", SIM, b'{"name": "sim", "materials": [{"preset": '
                                             b'"silk", "density": NaN}]}'), 422,
         ("density", "finite")),
    Case("sim-unknown-preset", post(SIM, {"name": "sim", "materials": ["kevlar"]}), 422,
         ("materials[0]", "kevlar")),
    Case("sim-substeps-zero", post(SIM, {"name": "sim", "substeps": 0}), 422, ("substeps",)),
    Case("sim-frames-huge", post(SIM, {"name": "sim", "motion": {"frames": 10**6}}), 422,
         ("frames",)),
    Case("sim-width-huge", post(SIM, {"name": "sim", "sizes": [{"width": 10}]}), 422,
         ("width",)),
    Case("sim-garment-cape", post(SIM, {"name": "sim", "garment": "cape"}), 422, ("garment",)),
    Case("sim-foreign-bvh", post(SIM, lambda w: {
        "name": "sim", "motion": {"bvh_upload_id": w.other["upload"]}}), 404,
        ("motion.bvh_upload_id",)),
    Case("sim-shape-out-of-range", post(SIM, {"name": "sim", "shape": {"height": -1}}), 422,
         ("height",)),
    # several motions (issue 20): each checked, errors naming motions[i]
    Case("sim-motion-and-motions", post(SIM, {"name": "sim", "motion": {"frames": 4},
                                              "motions": [{"frames": 4}]}), 422,
         ("motions", "not both")),
    Case("sim-motions-empty", post(SIM, {"name": "sim", "motions": []}), 422, ("motions",)),
    Case("sim-motions-seventeen", post(SIM, {"name": "sim", "motions": [
        {"speed": i / 10} for i in range(17)]}), 422, ("motions",)),
    Case("sim-motions-fps-mix", post(SIM, {"name": "sim", "motions": [
        {"fps": 30}, {"fps": 30, "speed": 1.2}, {"fps": 24}]}), 422, ("motions[2].fps", "24")),
    Case("sim-motions-window-beyond-clip", post(SIM, lambda w: {"name": "sim", "motions": [
        {"frames": 4}, {"bvh_upload_id": w.__dict__["case"]["bvh"], "frames": 2,
                        "start_frame": 5, "mirror": True}]}), 422,
         ("motions[1].start_frame", "3 frames at 30 fps", "tiny.bvh"),
         setup=uploads(bvh="tiny.bvh")),
    Case("sim-motions-foreign-bvh", post(SIM, lambda w: {"name": "sim", "motions": [
        {"frames": 4}, {"bvh_upload_id": w.other["upload"]}]}), 404,
        ("motions[1].bvh_upload_id", "{other_upload}")),
    Case("sim-motions-speed-with-bvh", post(SIM, lambda w: {"name": "sim", "motions": [
        {"bvh_upload_id": w.__dict__["case"]["bvh"], "frames": 2, "speed": 1.0}]}), 422,
        ("motions[0].speed",), setup=uploads(bvh="tiny.bvh")),
    Case("sim-motions-twice-the-same", post(SIM, {"name": "sim", "motions": [
        {"speed": 1.0}, {"speed": 1.0, "mirror": True}, {"speed": 1.0}]}), 422,
        ("motions[2]", "motions[0]")),
    # 8 materials x 1 size x 2 x (600 + 20 preroll) frames = 9920 > 4000
    Case("sim-motions-over-the-cost-cap", post(SIM, {
        "name": "sim", "materials": ["silk"] * 8,
        "motions": [{"frames": 600}, {"frames": 600, "speed": 1.5}]}), 422,
        ("motions", "9920", "4000")),
    Case("sim-motion-over-the-cost-cap", post(SIM, {
        "name": "sim", "materials": ["silk"] * 32, "motion": {"frames": 600}}), 422,
        ('"field": "motion"', "19840")),
    # --- aliases ---
    Case("alias-version-zero", raw("PUT", "/v1/models/m/aliases/prod", b'{"version": 0}'), 422,
         ("version",)),
    Case("alias-version-huge", raw("PUT", "/v1/models/m/aliases/prod",
                                   b'{"version": 1000000000000}'), 422, ("version",)),
    Case("alias-unknown-model", raw("PUT", "/v1/models/nothing/aliases/prod",
                                    b'{"version": 1}'), 404, ("nothing",)),
    Case("alias-delete-unknown-model", raw("DELETE", "/v1/models/nothing/aliases/prod", b""),
         404, ("nothing",)),
    # --- studios and keys ---
    Case("key-member-makes-admin", post("/v1/studios/{studio}/keys", {"role": "admin"}), 403,
         ("admin",)),
    Case("studio-member-creates", post("/v1/studios", {"name": "mine"}), 403, ("admin",)),
    Case("key-role-root", post("/v1/studios/{studio}/keys", {"role": "root"}), 422, ("role",)),
    Case("key-revoke-self", raw("DELETE", "/v1/keys/{own_key}", b""), 409,
         ("itself", "key_id")),
    Case("key-revoke-foreign", raw("DELETE", "/v1/keys/{other_key}", b""), 404,
         ("{other_key}",)),
    Case("key-foreign-studio", post("/v1/studios/{other_studio}/keys", {"name": "x"}), 404,
         ("{other_studio}",)),
    # --- paging and jobs ---
    Case("jobs-offset-beyond-bigint", get("/v1/jobs", {"offset": 2**63}), 422, ("offset",)),
    Case("jobs-offset-negative", get("/v1/jobs", {"offset": -1}), 422, ("offset",)),
    Case("jobs-limit-zero", get("/v1/jobs", {"limit": 0}), 422, ("limit",)),
    Case("jobs-limit-huge", get("/v1/jobs", {"limit": 10**6}), 422, ("limit",)),
    Case("jobs-unknown-state", get("/v1/jobs", {"state": "exploded"}), 422, ("state",)),
    Case("jobs-diagnostic-train", post("/v1/jobs", {"kind": "train"}), 422, ("kind",)),
    Case("jobs-sleep-nan", raw("POST", "/v1/jobs", b'{"kind": "sleep", "params": '
                                                   b'{"seconds": NaN}}'), 422,
         ("seconds", "finite")),
    Case("jobs-cancel-foreign", raw("POST", "/v1/jobs/{other_job}/cancel", b""), 404,
         ("{other_job}",)),
    Case("method-not-allowed", raw("PUT", "/v1/datasets", b"{}"), 405, ("Method Not Allowed",)),
]


def _fill(text: str, w: World) -> str:
    ids = {f"{{other_{k}}}": v for k, v in w.other.items()}
    for k, v in ids.items():
        text = text.replace(k, v)
    return text


def test_the_corpus_is_large_enough() -> None:
    assert len(CASES) >= 60
    assert len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_refused_and_nothing_is_stored(world: World, case: Case) -> None:
    with world.client() as c:
        me = c.get("/v1/me").json()
    world.__dict__["case"] = {"studio": me["studio_id"], "own_key": me["key_id"]}
    if case.setup is not None:
        world.__dict__["case"].update(case.setup(world))
    before = snapshot(world)
    r = case.call(world)
    # a small ingest waits for its job (sync_wait_seconds); on a loaded machine it may answer
    # 202 first: the failed job below is then the outcome checked
    slow_ingest = case.ingest_job and r.status_code == 202
    assert r.status_code == case.status or slow_ingest, r.text
    if r.status_code != 202:
        assert 400 <= r.status_code < 500
        body = r.json()
        assert set(body) == {"error", "detail"}, body
        text = json.dumps(body)
        for name in case.names:
            assert _fill(name, world) in text, (name, body)
    else:
        assert case.ingest_job
    after = snapshot(world)
    if case.ingest_job:
        # the failed job is the one change; it names the file (and frame) too
        new = sorted(set(after["jobs"]) - set(before["jobs"]))
        assert len(new) == 1, (before["jobs"], after["jobs"])
        with world.client() as c:
            job = wait_job(c, new[0], 300)
        assert job["state"] == "failed" and job["error"]["code"] == "invalid_data", job
        job_text = json.dumps(job["error"])
        for name in case.names:
            assert _fill(name, world) in job_text, (name, job["error"])
        assert "/tmp" not in job_text and "uploads/" not in job_text, job_text
        # once the job has ended: one still running when the 202 came back (a loaded
        # machine) has its scratch files in the data folder until it fails
        after = snapshot(world)
        after["jobs"] = before["jobs"]
    assert after == before


def test_a_good_garment_with_its_body_is_ingested_with_detected_units(world: World) -> None:
    """The refusals above are not blanket: the same files, declared nothing, are accepted."""
    ids = uploads(skirt_yup="skirt.zip", body="body.npz")(world)
    with world.client() as c:
        ds = c.post("/v1/datasets", json={"name": "good"}).json()["id"]
        r = c.post(f"/v1/datasets/{ds}/sequences", json={"sequences": [
            {"name": "yup", "clothing_upload_id": ids["skirt_yup"],
             "body_upload_id": ids["body"]}]})
        assert r.status_code == 201, r.text
        job = c.get(f"/v1/jobs/{r.json()['job']['id']}").json()
        assert any("detected units and up axis: units 'm' and up axis 'y'" in line["message"]
                   for line in job["log"]), job["log"]
        seqs = c.get(f"/v1/datasets/{ds}").json()["sequences"]
        assert [s["name"] for s in seqs] == ["yup"] and seqs[0]["n_frames"] == FRAMES


def test_creation_with_upload_longer_than_its_length_leaves_nothing(world: World) -> None:
    """Without a Content-Length (chunked), the overflow is seen while streaming: the upload row
    and its .part file go too."""
    folder = world.env.runtime.settings.uploads_dir
    before = sorted(p.name for p in folder.rglob("*") if p.is_file())

    def chunks() -> Iterator[bytes]:
        yield b"0123"
        yield b"456789"

    with world.client() as c:
        r = c.post("/v1/uploads", content=chunks(), headers={
            **TUS, "Upload-Length": "4", "Content-Type": "application/offset+octet-stream"})
    assert r.status_code == 413, r.text
    assert "Upload-Length" in r.text
    assert sorted(p.name for p in folder.rglob("*") if p.is_file()) == before
    with world.env.runtime.session_factory() as session:
        from sqlalchemy import func, select

        from app.models import Upload

        rows = session.scalar(select(func.count()).select_from(Upload).where(Upload.length == 4))
    assert rows == 0

