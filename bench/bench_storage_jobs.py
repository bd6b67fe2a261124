"""The cost of S3 against the local folder for a training and a synthesis: two services (each
PostgreSQL + Redis + the API in uvicorn + one Celery worker process), one with its files and
model store on the local folders, one on S3 (moto's server, on this machine), given the same
dataset; then a training job and a synchronous synthesis request are timed on each in turn
(local, S3, local, ...), medians of ``--repeat``.

A training on S3 reads the canonical arrays from the bucket (once per worker: they are cached)
and publishes the version there; a synthesis writes its result there (the model version is
fetched once per worker, then cached in memory). moto keeps objects in its own Python
process's memory on the same cores: the figures are this code against moto, not against a
production object store.

    python bench/bench_storage_jobs.py [--repeat 3] [--frames 100] [--topology anny]
        [--resolution 100,100]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "app"))

from _common import (  # noqa: E402
    SERVICE_JOB_SETTINGS,
    SERVICE_TOPOLOGY,
    SERVICE_TRAINING,
    ingest_dataset,
    synthesis_request,
)
from service_env import s3_settings, service_env, wait_job  # noqa: E402

from tests.s3server import moto_server  # noqa: E402


def main() -> int:
    from clothlayer.synthetic import generate_dataset

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--topology", default=SERVICE_TOPOLOGY,
                        help="Anny's topology (anny: dense)")
    parser.add_argument("--resolution", default="",
                        help="the skirt's rings,around (100,100: 10k vertices); default small")
    args = parser.parse_args()
    resolution = tuple(int(x) for x in args.resolution.split(",")) if args.resolution else None
    ds = generate_dataset(n_sequences=2, n_frames=args.frames, topology=args.topology,
                          garment="skirt", seed=0, resolution=resolution)  # type: ignore[arg-type]
    seq = ds.sequences[0]
    synth = synthesis_request(seq)
    quiet = {**SERVICE_JOB_SETTINGS, "sync_wait_seconds": 300}
    with tempfile.TemporaryDirectory() as tmpdir, moto_server() as s3, \
            contextlib.ExitStack() as stack:
        tmp = Path(tmpdir)
        clients: dict[str, tuple[Any, str]] = {}
        for label, extra in (("local folder", {}),
                             ("S3 (moto)", s3_settings(s3, "bench"))):
            folder = tmp / label.split()[0]
            folder.mkdir()
            env = stack.enter_context(service_env("postgres", folder, **quiet, **extra))
            env.start_worker()
            c = stack.enter_context(env.client(env.new_studio("bench")))
            clients[label] = (c, ingest_dataset(c, tmp, ds))

        def train(label: str) -> float:
            c, dataset = clients[label]
            t = time.perf_counter()
            r = c.post("/v1/models/skirt/versions", json={"dataset_id": dataset,
                                                           "config": SERVICE_TRAINING})
            job = wait_job(c, r.json()["id"], 600)
            assert job["state"] == "succeeded", job
            return time.perf_counter() - t

        def synthesize(label: str) -> float:
            c, _ = clients[label]
            t = time.perf_counter()
            r = c.post("/v1/models/skirt/versions/1/synthesize", json=synth)
            assert r.status_code == 200, r.text
            return time.perf_counter() - t

        for label in clients:  # the first training and synthesis warm each worker
            train(label)
            synthesize(label)
        times: dict[tuple[str, str], list[float]] = {}
        for _ in range(args.repeat):
            for stage, fn in (("training", train), ("synthesis", synthesize)):
                for label in clients:
                    times.setdefault((stage, label), []).append(fn(label))
    load = os.getloadavg()
    print(f"training ({len(ds.sequences)} sequences x {args.frames} frames x "
          f"{seq.clothing.n_vertices} vertices, {args.topology}, "
          f"{SERVICE_TRAINING}) and a synchronous synthesis of {args.frames} frames; medians of "
          f"{args.repeat}; {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f} at the end ({time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())})")
    for stage in ("training", "synthesis"):
        local = statistics.median(times[(stage, "local folder")])
        for label in clients:
            ts = times[(stage, label)]
            t = statistics.median(ts)
            print(f"  {stage:<10} {label:<14} {t:6.2f} s  ({t / local:.2f}x local)  runs: "
                  f"{', '.join(f'{x:.2f}' for x in ts)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
