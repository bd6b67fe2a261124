"""Scale-out: throughput and latency of training and synthesis jobs with 1, 2 and 4 Celery
worker processes on the same queues, and of simulation jobs with as many workers on the
simulation queue alone.

One service (PostgreSQL + Redis + the API in uvicorn; files on the local folder, or on S3 with
``--s3``: moto's server on this machine) holds one small dataset and a model trained from it.
For each worker count N, N worker processes consume ``default,synthesis`` (training is on
``default``, synthesis on ``synthesis``; every synthesis is made a job, ``sync_max_frames``
0); a warm-up burst of N jobs of each kind loads each worker's body model and model version,
then ``--jobs`` training jobs are submitted at once and waited for, then ``--jobs`` syntheses.
The workers are stopped and N new ones consume ``simulation`` alone for ``--sim-jobs``
simulations (a tiny skirt: ``TINY`` of tests/app/test_simulate.py). Latency is a job's
``finished_at - created_at`` (queueing included); throughput is the jobs over the time from
the first submission to the last finish. The core count and load average are printed: on a
machine shared with other work the figures are of that machine at that load.

    python bench/bench_scale.py [--workers 1,2,4] [--jobs 32] [--sim-jobs 12] [--frames 40] [--s3]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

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
from service_env import ServiceEnv, s3_settings, service_env, wait_job  # noqa: E402

#: The simulation of tests/app/test_simulate.py (a 256-vertex skirt, 4 frames, one material).
TINY: dict[str, Any] = {
    "materials": ["silk"],
    "body_model": f"anny:{SERVICE_TOPOLOGY}", "rings": 8, "around": 32,
    "motion": {"frames": 4, "fps": 30, "speed": 1.0}, "substeps": 5, "iterations": 3,
    "preroll_frames": 2,
}


def _at(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def _burst(c: Any, submit: Any, n: int, timeout: float = 900.0) -> dict[str, float]:
    """Submit ``n`` jobs at once, wait for them all: throughput and latency percentiles."""
    ids = [submit() for _ in range(n)]
    jobs = [wait_job(c, i, timeout) for i in ids]
    bad = [j for j in jobs if j["state"] != "succeeded"]
    assert not bad, bad[0]
    created = np.array([_at(j["created_at"]) for j in jobs])
    finished = np.array([_at(j["finished_at"]) for j in jobs])
    latency = finished - created
    span = float(finished.max() - created.min())
    return {"jobs": n, "per_minute": 60.0 * n / span, "span": span,
            "p50": float(np.percentile(latency, 50)), "p99": float(np.percentile(latency, 99))}


def _workers(env: ServiceEnv, n: int, queues: str) -> list[Any]:
    return [env.start_worker(f"{queues.split(',')[0]}{i}", queues) for i in range(n)]


def _stop(env: ServiceEnv, workers: list[Any]) -> None:
    for w in workers:
        w.stop()
        env.workers.remove(w)


def main() -> int:
    from clothlayer.synthetic import generate_dataset

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", default="1,2,4")
    parser.add_argument("--jobs", type=int, default=32, help="training and synthesis jobs each")
    parser.add_argument("--sim-jobs", type=int, default=12)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--s3", action="store_true", help="files and store on moto's S3")
    args = parser.parse_args()
    counts = [int(x) for x in args.workers.split(",")]
    ds = generate_dataset(n_sequences=2, n_frames=args.frames, topology=SERVICE_TOPOLOGY,
                          garment="skirt", seed=0)
    seq = ds.sequences[0]
    synth = synthesis_request(seq)
    quiet = {**SERVICE_JOB_SETTINGS, "sync_max_frames": 0}
    rows: list[tuple[int, str, dict[str, float]]] = []
    loads: list[tuple[float, float, float]] = [os.getloadavg()]
    with tempfile.TemporaryDirectory() as tmpdir, contextlib.ExitStack() as stack:
        tmp = Path(tmpdir)
        extra: dict[str, Any] = {}
        if args.s3:
            from tests.s3server import moto_server

            extra = s3_settings(stack.enter_context(moto_server()), "bench")
        env = stack.enter_context(service_env("postgres", tmp, **quiet, **extra))
        c = stack.enter_context(env.client(env.new_studio("bench")))
        ingester = _workers(env, 1, "default")
        dataset = ingest_dataset(c, tmp, ds)  # answered once the worker has ingested it
        _stop(env, ingester)

        def train() -> str:
            r = c.post("/v1/models/skirt/versions", json={"dataset_id": dataset,
                                                           "config": SERVICE_TRAINING})
            assert r.status_code == 202, r.text
            return str(r.json()["id"])

        def synthesize() -> str:
            r = c.post("/v1/models/skirt/versions/1/synthesize", json=synth)
            assert r.status_code == 202, r.text
            return str(r.json()["job"]["id"])

        names = iter(range(10**6))

        def simulate() -> str:
            r = c.post("/v1/datasets/simulated", json={**TINY, "name": f"sim{next(names)}"})
            assert r.status_code == 202, r.text
            return str(r.json()["job"]["id"])

        for n in counts:
            workers = _workers(env, n, "default,synthesis")
            _burst(c, train, n)  # warm-up: each worker loads the body, then a version
            _burst(c, synthesize, n)
            rows.append((n, "training", _burst(c, train, args.jobs)))
            rows.append((n, "synthesis", _burst(c, synthesize, args.jobs)))
            loads.append(os.getloadavg())
            _stop(env, workers)
            workers = _workers(env, n, "simulation")
            _burst(c, simulate, n)
            rows.append((n, "simulation", _burst(c, simulate, args.sim_jobs)))
            loads.append(os.getloadavg())
            _stop(env, workers)
    print(f"bench_scale: {os.cpu_count()} cores; training {len(ds.sequences)} sequences x "
          f"{args.frames} frames x {seq.clothing.n_vertices} vertices ({SERVICE_TOPOLOGY}, "
          f"{SERVICE_TRAINING}); "
          f"synthesis {args.frames} frames; simulation {TINY['rings']}x{TINY['around']} "
          f"skirt, {TINY['motion']['frames']} frames; files on "
          f"{'S3 (moto)' if args.s3 else 'the local folder'}; "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print("load average (1, 5, 15 min) at the start and after each worker count: "
          + "; ".join(f"{a:.2f} {b:.2f} {d:.2f}" for a, b, d in loads))
    print(f"{'workers':>7}  {'kind':<10} {'jobs':>4}  {'jobs/min':>8}  {'p50 s':>6}  "
          f"{'p99 s':>6}  {'span s':>6}")
    order = {"training": 0, "synthesis": 1, "simulation": 2}
    for n, kind, r in sorted(rows, key=lambda x: (order[x[1]], x[0])):
        print(f"{n:>7}  {kind:<10} {int(r['jobs']):>4}  {r['per_minute']:>8.1f}  "
              f"{r['p50']:>6.2f}  {r['p99']:>6.2f}  {r['span']:>6.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
