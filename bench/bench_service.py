"""Service benchmarks (printed figures, never assertions).

1. Upload throughput over loopback with tus PATCHes, against writing the same bytes to disk.
2. Synthesis latency p50/p99 for 100 frames of a ~10k-vertex garment through HTTP, against the
   core's own time for the same request.
3. Sustained synthesis requests per second with 16 concurrent clients (errors counted).

Runs the real thing: PostgreSQL + Redis (or ``--backend sqlite``), the API in uvicorn and one
Celery worker process.   python bench/bench_service.py [--backend sqlite] [--quick]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "app"))

from service_env import service_env, wait_job  # noqa: E402

TUS = {"Tus-Resumable": "1.0.0"}


def disk_write_seconds(data: bytes, path: Path) -> float:
    """Seconds to write ``data`` to ``path`` in 8 MiB writes and fsync it: the upload's bound."""
    t = time.perf_counter()
    with open(path, "wb") as f:
        for i in range(0, len(data), 8 * 1024 * 1024):
            f.write(data[i:i + 8 * 1024 * 1024])
        f.flush()
        os.fsync(f.fileno())
    return time.perf_counter() - t


def tus_upload_seconds(client, data: bytes, checksum: bool = False,
                       chunk: int = 8 * 1024 * 1024) -> float:
    """Seconds to send ``data`` as a new tus upload in ``chunk``-byte PATCHes (creation not
    timed), with a sha256 ``Upload-Checksum`` on each PATCH when ``checksum``."""
    r = client.post("/v1/uploads", headers={**TUS, "Upload-Length": str(len(data))})
    uid = r.headers["Location"].rsplit("/", 1)[1]
    t = time.perf_counter()
    for off in range(0, len(data), chunk):
        piece = data[off:off + chunk]
        headers = {**TUS, "Upload-Offset": str(off),
                   "Content-Type": "application/offset+octet-stream"}
        if checksum:
            import base64
            headers["Upload-Checksum"] = "sha256 " + base64.b64encode(
                hashlib.sha256(piece).digest()).decode()
        resp = client.patch(f"/v1/uploads/{uid}", content=piece, headers=headers)
        assert resp.status_code == 204, resp.text
    return time.perf_counter() - t


def bench_upload(env, key: str, tmp: Path, size_mb: int) -> None:
    data = os.urandom(size_mb * 1024 * 1024)
    disk = disk_write_seconds(data, tmp / "disk.bin")
    with env.client(key) as c:
        for checksum in (False, True):
            took = tus_upload_seconds(c, data, checksum)
            print(f"upload {size_mb} MiB in 8 MiB PATCHes{' + sha256' if checksum else ''}: "
                  f"{size_mb / took:7.1f} MB/s   (disk write+fsync: {size_mb / disk:7.1f} MB/s, "
                  f"ratio {disk / took:.2f})")


def make_model(env, key: str, tmp: Path, topology: str,
               resolution: tuple[int, int] = (100, 100)) -> tuple[object, dict]:
    """Train a model on generated data through the service; return (core model, request)."""
    import base64

    from clothlayer import formats
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.motion import WalkParameters, walk
    from clothlayer.synthetic import generate_dataset

    ds = generate_dataset(n_sequences=2, n_frames=40, topology=topology, garment="skirt", seed=0,
                          resolution=resolution)  # (100, 100): the 10k-vertex garment
    with env.client(key) as c:
        items = []
        for seq in ds.sequences:
            ids = []
            for name, writer in ((f"{seq.name}.zip", lambda p, s=seq: formats.write_sequence(
                    p, s.clothing)), (f"{seq.name}_body.npz",
                                      lambda p, s=seq: formats.write_body(p, s.body))):
                path = tmp / name
                writer(path)
                blob = path.read_bytes()
                meta = "filename " + base64.b64encode(name.encode()).decode()
                r = c.post("/v1/uploads", headers={**TUS, "Upload-Length": str(len(blob)),
                                                   "Upload-Metadata": meta})
                uid = r.headers["Location"].rsplit("/", 1)[1]
                c.patch(f"/v1/uploads/{uid}", content=blob, headers={
                    **TUS, "Upload-Offset": "0",
                    "Content-Type": "application/offset+octet-stream"})
                ids.append(uid)
            items.append({"name": seq.name, "clothing_upload_id": ids[0],
                          "body_upload_id": ids[1], "fps": 30})
        d = c.post("/v1/datasets", json={"name": "bench"}).json()
        r = c.post(f"/v1/datasets/{d['id']}/sequences", json={"sequences": items})
        assert r.status_code == 201, r.text
        r = c.post("/v1/models/bench/versions", json={
            "dataset_id": d["id"], "config": {"n_components": 40, "max_iterations": 300}})
        job = wait_job(c, r.json()["id"], 1800)
        assert job["state"] == "succeeded", job
        c.put("/v1/models/bench/aliases/production", json={"version": 1})
        studio = c.get("/v1/me").json()["studio_id"]
    from clothlayer.model import ClothingModel

    model = ClothingModel.load(env.runtime.store.version_dir(studio, "bench", 1))
    body = load_body_model(f"anny:{topology}")
    pose, translation = walk(body.joint_names, 100, 30.0, WalkParameters(speed=1.2))
    request = {"shape": {"height": 0.6}, "parameters": {},
               "motion": {"arrays": {"pose": pose.tolist(), "translation": translation.tolist(),
                                     "fps": 30}}}
    return model, request


def pct(values: list[float], q: float) -> float:
    values = sorted(values)
    return values[min(int(q * len(values)), len(values) - 1)]


SYNTHESIZE_URL = "/v1/models/bench/versions/production/synthesize"


def core_synthesis_seconds(model: object, request: dict) -> float:
    """Seconds of the core's own ``synthesize()`` for ``request``, in this process."""
    import numpy as np

    from clothlayer.synthesis import synthesize

    pose = np.asarray(request["motion"]["arrays"]["pose"])
    translation = np.asarray(request["motion"]["arrays"]["translation"])
    t = time.perf_counter()
    synthesize(model, pose=pose, translation=translation, shape=request["shape"],  # type: ignore[arg-type]
               fps=30.0)
    return time.perf_counter() - t


def http_synthesis_seconds(client, request: dict) -> float:
    """Seconds of one synchronous synthesis request through HTTP (answer received)."""
    t = time.perf_counter()
    r = client.post(SYNTHESIZE_URL, json=request)
    took = time.perf_counter() - t
    assert r.status_code == 200, r.text
    return took


def bench_synthesis(env, key: str, model: object, request: dict, n: int, clients: int,
                    seconds: float) -> None:
    core = [core_synthesis_seconds(model, request) for _ in range(5)]
    url = SYNTHESIZE_URL
    with env.client(key) as c:
        c.post(url, json=request)  # warm the worker's model cache
        lat = [http_synthesis_seconds(c, request) for _ in range(n)]
    print(f"synthesis 100 frames x {model.n_vertices} garment vertices via HTTP: "  # type: ignore[attr-defined]
          f"p50 {pct(lat, .5) * 1000:.0f} ms, p99 {pct(lat, .99) * 1000:.0f} ms   "
          f"(core alone in-process: p50 {statistics.median(core) * 1000:.0f} ms; "
          f"ratio {pct(lat, .5) / statistics.median(core):.2f})")

    errors = 0
    done = 0
    stop = time.monotonic() + seconds

    def client_loop() -> tuple[int, int]:
        ok = bad = 0
        with env.client(key) as c:
            while time.monotonic() < stop:
                r = c.post(url, json=request)
                if r.status_code == 200:
                    ok += 1
                else:
                    bad += 1
        return ok, bad

    t = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        for ok, bad in pool.map(lambda _: client_loop(), range(clients)):
            done += ok
            errors += bad
    took = time.perf_counter() - t
    print(f"sustained synthesis with {clients} concurrent clients, {len(env.workers)} worker(s): "
          f"{done / took:.2f} req/s over {took:.0f} s, {errors} errors")


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--backend", default="postgres", choices=["postgres", "sqlite"])
    parser.add_argument("--quick", action="store_true", help="small model, short runs")
    parser.add_argument("--upload-mb", type=int, default=256)
    args = parser.parse_args()
    os.environ.setdefault("ANNY_CACHE_DIR", str(Path.home() / ".cache/clothlayer/anny"))
    os.environ.setdefault("WARP_CACHE_PATH", str(Path.home() / ".cache/clothlayer/warp"))
    topology = "notoes_collapse10pc" if args.quick else "anny"
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        with service_env(args.backend, tmp, log_level="WARNING",
                         sync_wait_seconds=120, job_lease_seconds=60,
                         job_heartbeat_seconds=5, job_requeue_after_seconds=600,
                         reaper_interval_seconds=5) as env:
            key = env.new_studio("bench")
            bench_upload(env, key, tmp, 32 if args.quick else args.upload_mb)
            env.start_worker()
            model, request = make_model(env, key, tmp, topology)
            bench_synthesis(env, key, model, request, 10 if args.quick else 50, 16,
                            10 if args.quick else 30)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
