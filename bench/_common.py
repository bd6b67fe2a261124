"""Shared set-up of the benchmarks: a dense garment on Anny's default body, timing helpers."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("ANNY_CACHE_DIR", str(Path.home() / ".cache/clothlayer/anny"))
os.environ.setdefault("WARP_CACHE_PATH", str(Path.home() / ".cache/clothlayer/warp"))

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CLOTHLAYER_SHARED_DIR", REPO.parent / "shared"))


#: The modules whose code decides a body estimate (part of the estimation caches' keys): the
#: package, the body model, and the modules it calls into (the low-pass is
#: ``features.moving_average``: a change there once reused a stale crane estimate).
ESTIMATION_SOURCES = (*sorted(f"clothlayer/estimation/{p.name}"
                             for p in (REPO / "clothlayer/estimation").glob("*.py")),
                      "clothlayer/body/anny_model.py", "clothlayer/body/skinning.py",
                      "clothlayer/features.py")


@functools.cache
def source_digest(*modules: str) -> str:
    """Short SHA-256 of library modules' source (paths from the repository's root): part of
    a result cache's key, so a cached result is recomputed when the code behind it changes.
    Read once per process: the digest is of the code the run imported at its start."""
    h = hashlib.sha256()
    for m in modules:
        h.update((REPO / m).read_bytes())
    return h.hexdigest()[:16]


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    """Best wall time of ``repeat`` runs, seconds (the machine is shared and noisy)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def median_of(fn: Callable[[], object], repeat: int = 5) -> float:
    """Median wall time of ``repeat`` runs, seconds."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@dataclasses.dataclass(frozen=True)
class Alternated:
    """Wall times, seconds, of a candidate and its baseline run in turn, and their last
    results."""

    candidate: list[float]
    baseline: list[float]
    candidate_result: Any = None
    baseline_result: Any = None

    @property
    def candidate_median(self) -> float:
        return statistics.median(self.candidate)

    @property
    def baseline_median(self) -> float:
        return statistics.median(self.baseline)


def alternated(candidate: Callable[[], Any], baseline: Callable[[], Any],
               repeat: int = 3) -> Alternated:
    """Run ``baseline`` and ``candidate`` in turn ``repeat`` times each (B C B C ...), timing
    each call: on a shared machine a burst of load then hits both alike."""
    times: tuple[list[float], list[float]] = ([], [])
    results: list[Any] = [None, None]
    for _ in range(repeat):
        for i, fn in ((1, baseline), (0, candidate)):
            t0 = time.perf_counter()
            results[i] = fn()
            times[i].append(time.perf_counter() - t0)
    return Alternated(times[0], times[1], results[0], results[1])


def dense_skirt(body, n_rings: int = 100, n_around: int = 100):  # type: ignore[no-untyped-def]
    """A 10k-vertex skirt bound to ``body`` (n_rings * n_around vertices)."""
    from clothlayer.synthetic import make_garment

    return make_garment(body, "skirt", resolution=(n_rings, n_around))


def option_setting(defaults: Any, text: str) -> tuple[str, Any]:
    """``name=value`` (``--set``) typed by the option's default: a bool takes 1 or true, a
    tuple comma-separated numbers (empty for none)."""
    name, _, value = text.partition("=")
    if not hasattr(defaults, name):
        known = sorted(f.name for f in dataclasses.fields(defaults))
        raise SystemExit(f"--set {text}: {name!r} is not an option; options: {known}")
    default = getattr(defaults, name)
    if isinstance(default, bool):
        return name, value in ("1", "true", "True")
    if isinstance(default, tuple):
        return name, tuple(float(v) for v in value.split(",") if v)
    return name, type(default)(value)


# --- the service benchmarks (bench_scale, bench_storage_jobs) -------------------------------

#: A small dataset's body (Anny with most toes collapsed) and a quick training of it.
SERVICE_TOPOLOGY = "notoes_collapse10pc"
SERVICE_TRAINING: dict[str, Any] = {"n_components": 4, "max_iterations": 50}
#: Job settings of a benchmarked service: quiet logs; leases, requeues and the reaper slow
#: enough to cost nothing during a run, unlike the tests' fast ones.
SERVICE_JOB_SETTINGS: dict[str, Any] = {
    "log_level": "WARNING", "job_lease_seconds": 60, "job_heartbeat_seconds": 5,
    "job_requeue_after_seconds": 600, "reaper_interval_seconds": 5}


def synthesis_request(seq: Any) -> dict[str, Any]:
    """A synthesis request replaying ``seq``'s body motion on a taller body."""
    return {"shape": {"height": 0.5}, "parameters": {},
            "motion": {"arrays": {"pose": seq.body.pose.tolist(),
                                  "translation": seq.body.translation.tolist(), "fps": 30}}}


def ingest_dataset(c: Any, tmp: Path, ds: Any) -> str:
    """Upload ``ds``'s sequences (tus, with the client ``c``) into a new dataset and add them;
    its id (the request answers once a worker has ingested them). Needs tests/app on the path."""
    from service_env import upload_bytes

    from clothlayer import formats

    items = []
    for seq in ds.sequences:
        formats.write_sequence(tmp / f"{seq.name}.zip", seq.clothing)
        formats.write_body(tmp / f"{seq.name}.npz", seq.body)
        items.append({"name": seq.name, "fps": 30, "units": "m", "up_axis": "z",
                      "clothing_upload_id": upload_bytes(c, f"{seq.name}.zip", (
                          tmp / f"{seq.name}.zip").read_bytes()),
                      "body_upload_id": upload_bytes(c, f"{seq.name}.npz", (
                          tmp / f"{seq.name}.npz").read_bytes())})
    d = c.post("/v1/datasets", json={"name": "bench"}).json()
    r = c.post(f"/v1/datasets/{d['id']}/sequences", json={"sequences": items})
    assert r.status_code == 201, r.text
    return str(d["id"])
