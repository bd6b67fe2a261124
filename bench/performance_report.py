"""Every stage of the pipeline against its bound, in one report: issue 21's table, measured.

Each row runs the stage's own benchmark code (``bench_*.py``) and measures its baseline in the
same run, alternated with clothlayer's candidate (baseline, candidate, baseline, ...; medians of
``--repeat``, 3 by default), then gives the ratio, the issue's target and whether it is met. A row
that fails records its error in the report and the others still run. The header holds what
decides how far the figures can be trusted: the machine's cores and load averages (at the start,
at each row's start, at the end), the BLAS thread setting, the commit and whether the working tree
was dirty, the date. The text around the table is generated from the figures.

Run (5-6 minutes on the project's 2-core machine; the report gives its own run time)::

    .venv/bin/python bench/performance_report.py            # -> docs/results/performance.md
    .venv/bin/python bench/performance_report.py --quick    # small sizes, -> /tmp, a smoke check
    .venv/bin/python bench/performance_report.py --only pca,obj --out /tmp/p.md

Needs PostgreSQL and Redis for the service rows (``--backend sqlite`` otherwise) and
``../shared/data/capture/crane_obj.zip`` for the OBJ row (reported as not measured without it).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import os
import platform
import resource
import shlex
import subprocess
import sys
import tempfile
import time
import traceback
import zipfile
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from multiprocessing import get_context
from pathlib import Path
from typing import Any

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
sys.path.insert(0, str(BENCH))
sys.path.insert(1, str(REPO))

from _common import alternated  # noqa: E402

DEFAULT_OUT = REPO / "docs" / "results" / "performance.md"
QUICK_OUT = Path(tempfile.gettempdir()) / "clothlayer-performance-quick.md"


@dataclasses.dataclass(frozen=True)
class Sizes:
    """What each row measures. :data:`FULL` holds the issue's sizes; a row run at other sizes
    says so in the report."""

    #: frames, components, skirt rings, skirt vertices around (rings * around vertices)
    synthesis: tuple[int, int, int, int] = (1000, 100, 100, 100)
    #: (frames, vertices) of the offset matrices, 3 coordinates per vertex
    pca: tuple[tuple[int, int], ...] = ((175, 10_002), (2_000, 10_000))
    #: crane members read (None: the whole zip)
    obj_members: int | None = None
    upload_mib: int = 256
    #: alternations of the in-process and the HTTP synthesis (p50 = median)
    http_requests: int = 5
    http_topology: str = "anny"
    http_resolution: tuple[int, int] = (100, 100)
    association_skirt: tuple[int, int] = (100, 100)
    #: frames, skirt rings, around
    training: tuple[int, int, int] = (175, 100, 100)
    simulation_frames: int = 20
    #: (rings, around, VBD iterations)
    simulation: tuple[tuple[int, int, int], ...] = ((50, 60, 3), (100, 100, 5))


FULL = Sizes()
QUICK = Sizes(synthesis=(100, 20, 30, 40), pca=((175, 1_000), (500, 1_000)), obj_members=20,
              upload_mib=16, http_requests=3, http_topology="notoes_collapse10pc",
              http_resolution=(30, 40), association_skirt=(30, 40), training=(30, 30, 40),
              simulation_frames=3, simulation=((20, 30, 1),))


@dataclasses.dataclass(frozen=True)
class Target:
    """The issue's target for a row's figure: ``figure op value``."""

    op: str  # ">=", "<=" or "<"
    value: float
    text: str

    def met(self, figure: float) -> bool:
        if self.op == ">=":
            return figure >= self.value
        if self.op == "<=":
            return figure <= self.value
        if self.op == "<":
            return figure < self.value
        raise ValueError(f"unknown target operator {self.op!r}")

    def shortfall(self, figure: float) -> float:
        """How many times the figure misses the target by (1 or less when it is met)."""
        if self.op == ">=":
            return self.value / figure if figure > 0 else float("inf")
        return figure / self.value


@dataclasses.dataclass
class Row:
    stage: str
    measured: str = ""
    candidate: str = ""
    baseline: str = ""
    figure: float | None = None  # the number compared with the target
    figure_text: str = ""
    target: Target | None = None
    notes: list[str] = dataclasses.field(default_factory=list)
    error: str = ""
    seconds: float = 0.0
    load: tuple[float, float, float] = (0.0, 0.0, 0.0)
    others: float = 0.0  # cores used by other processes, mean over the row

    @property
    def passed(self) -> bool | None:
        if self.error or self.figure is None or self.target is None:
            return None
        return self.target.met(self.figure)

    @property
    def result(self) -> str:
        if self.error:
            return "not measured"
        return {True: "pass", False: "miss", None: "—"}[self.passed]


# -- pure helpers ------------------------------------------------------------------------------

def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub markdown table; ``|`` and newlines inside cells are escaped."""
    def cell(text: str) -> str:
        return str(text).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def smaller_note(name: str, used: Any, full: Any) -> list[str]:
    """A note when a row ran at other sizes than the issue's."""
    return [] if used == full else [f"smaller than the issue's size: {name} {used} instead of "
                                    f"{full}"]


def fmt_s(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"


def times_text(times: Sequence[float]) -> str:
    return ", ".join(fmt_s(t) for t in times)


# -- rows --------------------------------------------------------------------------------------

def row_synthesis(sizes: Sizes, repeat: int, **_: Any) -> list[Row]:
    """Synthesis: ``synthesize()`` on an ``n``-vertex skirt with ``k`` components over a walk
    (every step: γ, coefficients, offsets, reposing, collision pass, report), against one
    float32 ``(T, k) @ (k, 3n)`` product, the PCA decode's shape; the figure is the product's
    time over the synthesis's (the fraction of the product's speed reached)."""
    import numpy as np
    from bench_synthesis import synthesis_case

    from clothlayer.synthesis import synthesize

    frames, k, rings, around = sizes.synthesis
    model, _, pose, translation = synthesis_case(frames, k, rings, around)
    synthesize(model, pose=pose[:10], translation=translation[:10])  # warm caches
    k_fit = model.pca.n_components_
    coeffs = np.random.default_rng(0).normal(size=(frames, k_fit)).astype(np.float32)
    comps = np.ascontiguousarray(model.pca.components_, dtype=np.float32)
    runs = alternated(lambda: synthesize(model, pose=pose, translation=translation),
                      lambda: coeffs @ comps, repeat)
    t_s, t_p = runs.candidate_median, runs.baseline_median
    notes = smaller_note("(frames, components, rings, around)", sizes.synthesis, FULL.synthesis)
    notes.append(f"synthesis {times_text(runs.candidate)}; product {times_text(runs.baseline)}")
    return [Row("synthesis", f"{model.n_vertices} vertices, {k_fit} components, {frames} frames",
                f"{fmt_s(t_s)} ({frames / t_s:.0f} frames/s)",
                f"{fmt_s(t_p)} ({frames / t_p:.0f} frames/s)",
                t_p / t_s, f"{100 * t_p / t_s:.2f} % of the product's speed",
                Target(">=", 0.5, "≥ 50 %"), notes=notes)]


def row_pca(sizes: Sizes, repeat: int, **_: Any) -> list[Row]:
    """PCA at equal error: ``OffsetPCA(40).fit`` against scikit-learn's
    ``PCA(40, svd_solver="randomized")`` on the same cloth-like offset matrix
    (``bench_pca.offset_matrix``); the figure is scikit-learn's time over ours, and a row passes
    only when our mean vertex error is within 1 % of scikit-learn's or below it."""
    from bench_pca import K, mean_vertex_error_mm, offset_matrix
    from sklearn.decomposition import PCA

    from clothlayer.subspace import OffsetPCA

    rows = []
    for i, (frames, vertices) in enumerate(sizes.pca):
        with measured(Row("PCA at equal error"), rows) as row:
            X = offset_matrix(frames, vertices)
            runs = alternated(
                partial(OffsetPCA(K).fit, X),
                partial(PCA(n_components=K, svd_solver="randomized", random_state=0).fit, X),
                repeat)
            ours, sk = runs.candidate_result, runs.baseline_result
            e_ours = mean_vertex_error_mm(X, ours.mean_, ours.components_)
            e_sk = mean_vertex_error_mm(X, sk.mean_, sk.components_)
            t_o, t_sk = runs.candidate_median, runs.baseline_median
            equal = e_ours <= 1.01 * e_sk
            row.measured = f"{X.shape[0]} × {X.shape[1]}, k = {K}"
            row.candidate = f"{fmt_s(t_o)}, {e_ours:.4f} mm ({ours.solver_})"
            row.baseline = f"{fmt_s(t_sk)}, {e_sk:.4f} mm"
            row.figure = t_sk / t_o if equal else 0.0
            row.figure_text = f"{t_sk / t_o:.2f}× scikit-learn's speed"
            row.target = Target(">=", 10.0, "≥ 10×")
            if not equal:
                row.notes.append(f"errors not equal: ours {e_ours:.4f} mm > 1.01 × "
                                 f"scikit-learn's {e_sk:.4f} mm, so the row misses whatever "
                                 "the speed")
            full = FULL.pca[i] if i < len(FULL.pca) else None
            row.notes += smaller_note("(frames, vertices)", (frames, vertices), full)
            row.notes.append(f"OffsetPCA {times_text(runs.candidate)}; scikit-learn "
                             f"{times_text(runs.baseline)}")
    return rows


def row_obj(sizes: Sizes, repeat: int, tmp: Path, **_: Any) -> list[Row]:
    """OBJ sequence ingest of the crane capture zip, end to end (zip read, decompression,
    parse, stacking): ``read_mesh_sequence(zip)`` against ``trimesh.load(member,
    process=False)`` on each member (``bench_obj_read._trimesh_frames``); positions checked
    identical; the figure is trimesh's time over ours."""
    import numpy as np
    from bench_obj_read import DATA, _trimesh_frames

    from clothlayer.formats import read_mesh_sequence
    from clothlayer.formats.archive import natural_key

    if not DATA.exists():
        return [Row("OBJ sequence ingest", error=f"not measured: {DATA.resolve()} is absent "
                    "(needs ../shared/data)")]
    path = DATA
    with zipfile.ZipFile(DATA) as zf:
        names = sorted((n for n in zf.namelist() if n.endswith(".obj")), key=natural_key)
        if sizes.obj_members is not None:
            names = names[:sizes.obj_members]
            path = tmp / "crane_part.zip"
            with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as out:
                for n in names:
                    out.writestr(n, zf.read(n))
    with zipfile.ZipFile(path) as zf:
        runs = alternated(lambda: read_mesh_sequence(path),
                          lambda: _trimesh_frames(zf, names), repeat)
    seq, ref = runs.candidate_result, runs.baseline_result
    same = bool(np.array_equal(seq.vertices, ref))
    t_o, t_t = runs.candidate_median, runs.baseline_median
    notes = smaller_note("members", len(names), 175) if sizes.obj_members else []
    notes.append(f"positions identical to trimesh's: {'yes' if same else 'NO'}")
    notes.append(f"read_mesh_sequence {times_text(runs.candidate)}; trimesh "
                 f"{times_text(runs.baseline)}")
    return [Row("OBJ sequence ingest, end to end",
                f"{path.name}: {len(names)} frames × {seq.n_vertices} vertices",
                f"{fmt_s(t_o)} ({1e3 * t_o / len(names):.1f} ms/frame)",
                f"{fmt_s(t_t)} ({1e3 * t_t / len(names):.1f} ms/frame)",
                t_t / t_o if same else 0.0, f"{t_t / t_o:.2f}× trimesh's speed",
                Target(">=", 10.0, "≥ 10×"), notes=notes)]


def row_service(sizes: Sizes, repeat: int, tmp: Path, backend: str, **_: Any) -> list[Row]:
    """The service, for real (database, broker, the API in uvicorn, one Celery worker
    process; ``bench_service``). Upload: the same random bytes sent as a tus upload in 8 MiB
    PATCHes over loopback, against written to a file in 8 MiB writes and fsynced; the figure is
    the upload's throughput over the disk's. HTTP synthesis: one synchronous request for 100
    frames of the skirt through HTTP against the core's ``synthesize()`` for the same request in
    this process; the figure is the HTTP p50 (median) over the in-process median."""
    import bench_service as bs

    rows: list[Row] = []
    with bs.service_env(backend, tmp, log_level="WARNING", sync_wait_seconds=120,
                        job_lease_seconds=60, job_heartbeat_seconds=5,
                        job_requeue_after_seconds=600, reaper_interval_seconds=5) as env:
        key = env.new_studio("bench")

        def upload() -> Row:
            data = os.urandom(sizes.upload_mib * 1024 * 1024)
            mb = len(data) / 1e6
            with env.client(key) as c:
                runs = alternated(lambda: bs.tus_upload_seconds(c, data),
                                  lambda: bs.disk_write_seconds(data, tmp / "disk.bin"), repeat)
            t_u, t_d = runs.candidate_median, runs.baseline_median
            notes = smaller_note("MiB", sizes.upload_mib, FULL.upload_mib)
            notes.append(f"upload {times_text(runs.candidate)}; disk {times_text(runs.baseline)}")
            notes.append(f"backend {backend}")
            return Row("tus upload over loopback", f"{sizes.upload_mib} MiB, 8 MiB PATCHes",
                       f"{mb / t_u:.0f} MB/s", f"{mb / t_d:.0f} MB/s (write + fsync)",
                       t_d / t_u, f"{t_d / t_u:.2f}× disk write speed",
                       Target(">=", 0.5, "≥ 0.5×"), notes=notes)

        def http() -> Row:
            env.start_worker()
            model, request = bs.make_model(env, key, tmp, sizes.http_topology,
                                           sizes.http_resolution)
            with env.client(key) as c:
                bs.core_synthesis_seconds(model, request)  # warm both caches
                bs.http_synthesis_seconds(c, request)
                runs = alternated(lambda: bs.http_synthesis_seconds(c, request),
                                  lambda: bs.core_synthesis_seconds(model, request),
                                  sizes.http_requests)
            t_h, t_c = runs.candidate_median, runs.baseline_median
            notes = smaller_note("(topology, resolution)",
                                 (sizes.http_topology, sizes.http_resolution),
                                 (FULL.http_topology, FULL.http_resolution))
            notes.append(f"{sizes.http_requests} alternations: HTTP {times_text(runs.candidate)}; "
                         f"in process {times_text(runs.baseline)}")
            return Row("HTTP synthesis, p50",
                       f"100 frames × {model.n_vertices} vertices",  # type: ignore[attr-defined]
                       fmt_s(t_h), fmt_s(t_c) + " in process", t_h / t_c,
                       f"{t_h / t_c:.2f}× the in-process call", Target("<=", 2.0, "≤ 2×"),
                       notes=notes)

        for stage, fn in (("tus upload over loopback", upload), ("HTTP synthesis, p50", http)):
            rows += guarded(stage, partial(_as_list, fn))
    return rows


def _as_list(fn: Callable[[], Row]) -> list[Row]:
    return [fn()]


def row_association(sizes: Sizes, repeat: int, **_: Any) -> list[Row]:
    """Association of a ~10k-vertex garment to Anny's 13.7k-vertex body, sparse (ray
    casting) then fuzzy (geodesic kernels) step (``bench_association``), for the tight shirt
    and the flared skirt; the figure is the whole association's seconds (the target is
    absolute); the baseline column gives, for scale, a KD-tree nearest body vertex per garment
    vertex on the same inputs."""
    from bench_association import load_body, shirt, skirt
    from scipy.spatial import cKDTree

    from clothlayer import association

    body_v, body_f = load_body()
    warm_v, warm_f = skirt(8, 16)
    association.sparse_association(warm_v, warm_f, body_v, body_f)  # compile the ray kernel
    rows = []
    garments = (("shirt", lambda: shirt(body_v, body_f)),
                ("skirt", lambda: skirt(*sizes.association_skirt)))
    for name, make in garments:
        with measured(Row(f"association, {name}"), rows) as row:
            cv, cf = make()
            fuzzy_times: list[float] = []

            def both(cv: Any = cv, cf: Any = cf, fuzzy_times: list[float] = fuzzy_times) -> Any:
                sc, sb = association.sparse_association(cv, cf, body_v, body_f)
                t0 = time.perf_counter()
                out = association.fuzzy_association(cv, cf, body_v, body_f, sc, sb, n_f=4)
                fuzzy_times.append(time.perf_counter() - t0)
                return out

            def nearest(cv: Any = cv) -> Any:  # tree built inside, as in bench_association
                return cKDTree(body_v).query(cv, k=1)

            runs = alternated(both, nearest, repeat)
            t_a, t_k = runs.candidate_median, runs.baseline_median
            fuzzy = sorted(fuzzy_times)[len(fuzzy_times) // 2]
            row.measured = f"{len(cv)} × {len(body_v)} vertices"
            row.candidate = f"{fmt_s(t_a)} (fuzzy step {fmt_s(fuzzy)})"
            row.baseline = f"KD-tree nearest vertex {fmt_s(t_k)} (for scale)"
            row.figure = t_a
            row.figure_text = f"{t_a:.2f} s ({t_a / t_k:.0f}× the KD-tree)"
            row.target = Target("<", 2.0, "< 2 s")
            if name == "skirt":
                row.notes += smaller_note("(rings, around)", sizes.association_skirt,
                                          FULL.association_skirt)
            reached = float(runs.candidate_result.reached.mean())
            row.notes.append(f"garment vertices reached by a kernel: {reached:.1%}")
            row.notes.append(f"association {times_text(runs.candidate)}; KD-tree "
                             f"{times_text(runs.baseline)}")
    return rows


def _status_bytes(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f"{field} not in /proc/self/status")


def training_peak(frames: int, rings: int, around: int) -> dict[str, float]:
    """In a fresh process: make the crane-sized case, reset the resident-set high-water mark
    (``/proc/self/clear_refs``), train, and read the mark back."""
    import gc

    from bench_training import crane_sized_case

    from clothlayer.sequence import Dataset
    from clothlayer.training import TrainingConfig, train_model

    _, seq = crane_sized_case(frames, rings, around)
    gc.collect()
    before = _status_bytes("VmRSS")
    Path("/proc/self/clear_refs").write_text("5")  # VmHWM := VmRSS
    t0 = time.perf_counter()
    model = train_model(Dataset((seq,)), TrainingConfig(n_components=40))
    seconds = time.perf_counter() - t0
    peak = _status_bytes("VmHWM")
    return {"frames": seq.clothing.n_frames, "vertices": seq.clothing.n_vertices,
            "matrix_bytes": seq.clothing.n_frames * seq.clothing.n_vertices * 3 * 8,
            "rss_before": before, "peak": peak, "seconds": seconds,
            "components": model.pca.n_components_,
            "E_train_mm": float(model.manifest["metrics"]["E_train_mm"])}


def row_training(sizes: Sizes, repeat: int, **_: Any) -> list[Row]:
    """Training, crane-sized: ``train_model`` (``TrainingConfig(n_components=40)``, as in
    ``bench_training``; the model keeps the components it selects) on one sequence of a 10k-vertex
    skirt, in a fresh process (``bench_training.crane_sized_case``); the figure is the growth of
    the process's resident set during training (its high-water mark, reset once the data is
    made, minus the resident set then) over the float64 offset matrix, frames × 3 n_C × 8 bytes.
    Memory is measured once: it does not depend on the machine's load."""
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        d = pool.submit(training_peak, *sizes.training).result()
    grown = d["peak"] - d["rss_before"]
    ratio = grown / d["matrix_bytes"]
    notes = smaller_note("(frames, rings, around)", sizes.training, FULL.training)
    notes.append(f"train_model {d['seconds']:.1f} s, E_train {d['E_train_mm']:.2f} mm; resident "
                 f"set {d['rss_before'] / 2**20:.0f} MiB before, {d['peak'] / 2**20:.0f} MiB at "
                 "the peak")
    return [Row("training, crane-sized", f"{int(d['frames'])} frames × {int(d['vertices'])} "
                f"vertices, {int(d['components'])} components",
                f"peak +{grown / 2**20:.0f} MiB",
                f"offset matrix {d['matrix_bytes'] / 2**20:.0f} MiB",
                ratio, f"{ratio:.1f}× the matrix", Target("<=", 2.0, "≤ 2×"), notes=notes)]


def row_simulation(sizes: Sizes, repeat: int, **_: Any) -> list[Row]:
    """Simulation ÷ synthesis per frame: newton's VBD (20 substeps) simulating an A-line
    skirt on Anny walking, then a model trained on that sequence synthesizing the same garment
    on the same motion (``bench_simulation.run``; kernels compiled first, untimed); the figure
    is seconds per simulated frame over seconds per synthesized frame. The simulation runs once
    (its per-frame figure is a mean over the frames); the synthesis is the best of 3."""
    import bench_simulation

    bench_simulation.warm_up()
    rows = []
    for i, (rings, around, iterations) in enumerate(sizes.simulation):
        with measured(Row("simulation ÷ synthesis per frame"), rows) as row:
            d = bench_simulation.run(sizes.simulation_frames, rings, around, iterations)
            sim, synth = float(d["sim_s_per_frame"]), float(d["synth_ms_per_frame"]) / 1e3  # type: ignore[arg-type]
            ratio = sim / synth
            row.measured = (f"{d['cloth_vertices']} vertices, {d['frames']} frames, "
                            f"{d['substeps']} substeps × {d['iterations']} iterations")
            row.candidate = f"synthesis {1e3 * synth:.1f} ms/frame"
            row.baseline = f"newton VBD {sim:.2f} s/frame"
            row.figure = ratio
            row.figure_text = f"{ratio:.0f}×"
            row.target = Target(">=", 1e4, "≥ 10⁴×")
            full = FULL.simulation[i] if i < len(FULL.simulation) else None
            row.notes += smaller_note("(rings, around, iterations)", (rings, around, iterations),
                                      full)
            row.notes += smaller_note("frames", sizes.simulation_frames, FULL.simulation_frames)
            row.notes.append(f"simulation: max penetration {d['penetration_mm_max']} mm, "
                             f"stretch max {d['stretch_max']}")
    return rows


#: name (for --only) -> row function, in the issue's order
ROWS: dict[str, Callable[..., list[Row]]] = {
    "synthesis": row_synthesis, "pca": row_pca, "obj": row_obj, "service": row_service,
    "association": row_association, "training": row_training, "simulation": row_simulation,
}
STAGE_NAMES = {"synthesis": "synthesis", "pca": "PCA at equal error",
               "obj": "OBJ sequence ingest, end to end", "service": "service (upload, HTTP)",
               "association": "association", "training": "training, crane-sized",
               "simulation": "simulation ÷ synthesis per frame"}


# -- running and writing ------------------------------------------------------------------------

def error_text(exc: BaseException) -> str:
    where = traceback.extract_tb(exc.__traceback__)
    last = f" (at {Path(where[-1].filename).name}:{where[-1].lineno})" if where else ""
    return f"{type(exc).__name__}: {exc}{last}".strip()


def _busy_seconds() -> float:
    """CPU seconds the whole machine has spent busy since boot (``/proc/stat``)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    user, nice, system, _idle, _iowait, irq, softirq, steal = fields[:8]
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def _own_seconds() -> float:
    """CPU seconds of this process and its reaped children (the training row's child)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


class Meter:
    """A row's wall time, the load average at its start, and the cores other processes used
    meanwhile (the machine's busy CPU time minus this process's, over the wall time): the load
    average lags by a minute and counts this process too, so it cannot say which rows shared
    the machine."""

    def __init__(self) -> None:
        self.load = os.getloadavg()
        self.t0, self.busy0, self.own0 = time.perf_counter(), _busy_seconds(), _own_seconds()

    def stop(self, row: Row) -> None:
        wall = time.perf_counter() - self.t0
        others = (_busy_seconds() - self.busy0) - (_own_seconds() - self.own0)
        row.seconds, row.load, row.others = wall, self.load, max(others, 0.0) / max(wall, 1e-9)


@contextlib.contextmanager
def measured(row: Row, rows: list[Row]) -> Iterator[Row]:
    """Meter one row of a row function's loop and append it to ``rows``; an exception inside
    becomes the row's error, so one size or garment failing keeps the others' figures."""
    meter = Meter()
    try:
        yield row
    except Exception as exc:
        row.error = error_text(exc)
    meter.stop(row)
    rows.append(row)


def guarded(stage: str, fn: Callable[[], list[Row]]) -> list[Row]:
    """Run one row's function; an exception becomes a row saying why, with the time and the
    load of its start."""
    meter = Meter()
    try:
        rows = fn()
    except Exception as exc:
        traceback.print_exc()
        rows = [Row(stage, error=error_text(exc))]
    for r in rows:
        if not r.seconds:  # rows of their own (PCA sizes, garments) were metered alone
            meter.stop(r)
    return rows


def git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True,
                              check=True).stdout.rstrip("\n")
    except (OSError, subprocess.CalledProcessError) as exc:
        return f"unknown ({exc})"


def machine() -> dict[str, Any]:
    dirty = [line[3:] for line in git("status", "--porcelain").splitlines() if line.strip()]
    return {"commit": git("rev-parse", "--short", "HEAD"), "dirty": dirty,
            "cores": os.cpu_count(), "usable": len(os.sched_getaffinity(0)),
            "python": platform.python_version(), "host": platform.node(),
            "omp": os.environ.get("OMP_NUM_THREADS", "unset")}


def summary(rows: Sequence[Row], cores: int) -> list[str]:
    """The text around the table, from the figures."""
    measured = [r for r in rows if r.passed is not None]
    passed = [r for r in measured if r.passed]
    failed = [r for r in rows if r.error]
    lines = [f"{len(passed)} of {len(measured)} measured rows meet the issue's target"
             + (f"; {len(failed)} row(s) not measured (the reason is in the row)" if failed
                else "") + "."]
    misses = sorted((r for r in measured if not r.passed),
                    key=lambda r: -r.target.shortfall(r.figure))  # type: ignore[union-attr,arg-type]
    if misses:
        lines.append("")
        lines.append("Misses, furthest from the target first:")
        for r in misses:
            short = r.target.shortfall(r.figure)  # type: ignore[union-attr,arg-type]
            lines.append(f"- {r.stage} ({r.measured}): {r.figure_text} against "
                         f"{r.target.text}, "  # type: ignore[union-attr]
                         f"{short:.3g}× short")
    if passed:
        lines.append("")
        lines.append("Met: " + "; ".join(f"{r.stage} ({r.measured}): {r.figure_text}"
                                          for r in passed) + ".")
    busy = [r for r in rows if r.others > 0.25]
    if busy:
        lines.append("")
        lines.append(f"Other processes used more than a quarter of a core (of {cores}) on average "
                     "while these rows ran, so their figures shared the machine (for the service "
                     "rows that includes the service's own worker and database): "
                     + "; ".join(f"{r.stage} ({r.measured}) {r.others:.2f} cores" for r in busy)
                     + ".")
    else:
        lines.append("")
        lines.append("No row shared the machine: other processes used at most "
                     f"{max((r.others for r in rows), default=0.0):.2f} cores on average while "
                     "any row ran.")
    return lines


def render(rows: Sequence[Row], info: dict[str, Any], started: datetime.datetime,
           load_start: tuple[float, ...], load_end: tuple[float, ...], seconds: float,
           command: str, quick: bool, repeat: int, ran: Sequence[str]) -> str:
    kind = "quick smoke check, small sizes" if quick else "full sizes"
    dirty = info["dirty"]
    tree = "clean" if not dirty else ("dirty: " + ", ".join(dirty[:8])
                                      + (f" and {len(dirty) - 8} more" if len(dirty) > 8 else ""))
    head = [
        "# Performance: every stage against its bound (issue 21)",
        "",
        f"Generated by `bench/performance_report.py` ({kind}); do not edit by hand.",
        "",
        f"- date: {started:%Y-%m-%d %H:%M} UTC, run time {seconds / 60:.1f} min",
        f"- command: `{command}`",
        f"- commit: `{info['commit']}`, working tree {tree}",
        f"- machine: {info['cores']} cores ({info['usable']} usable), Python {info['python']}, "
        f"OMP_NUM_THREADS={info['omp']}",
        f"- load average (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in load_start)} at the "
        f"start, {', '.join(f'{x:.2f}' for x in load_end)} at the end",
        f"- method: baseline and candidate alternated in one process, medians of {repeat} "
        "unless a row's note says otherwise",
        "",
    ]
    table = markdown_table(
        ["stage", "measured", "clothlayer", "baseline (same run)", "ratio", "target", "result"],
        [[r.stage, r.measured, r.candidate, r.baseline, r.figure_text,
          r.target.text if r.target else "", r.result] for r in rows])
    details = markdown_table(
        ["stage", "row time", "load at its start", "other processes' CPU", "notes"],
        [[r.stage, f"{r.seconds:.0f} s", f"{r.load[0]:.2f}", f"{r.others:.2f} cores",
          "; ".join(([f"**error**: {r.error}"] if r.error else []) + r.notes)] for r in rows])
    method = ["## What each row measures", ""]
    for name in ran:
        doc = " ".join((ROWS[name].__doc__ or "").split())
        method.append(f"- {doc}")
    return "\n".join([*head, table, "", *summary(rows, int(info["cores"] or 1)), "",
                      "## Per row", "", details, "", *method, ""])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help=f"small sizes, a smoke check (default output {QUICK_OUT})")
    parser.add_argument("--out", type=Path, help=f"the report (default {DEFAULT_OUT})")
    parser.add_argument("--only", default="", help=f"comma-separated rows of {list(ROWS)}")
    parser.add_argument("--repeat", type=int, default=3, help="alternations per row (medians)")
    parser.add_argument("--backend", default="postgres", choices=["postgres", "sqlite"],
                        help="the service rows' database and broker")
    args = parser.parse_args(argv)
    only = [n for n in args.only.split(",") if n]
    unknown = sorted(set(only) - set(ROWS))
    if unknown:
        parser.error(f"--only: unknown rows {unknown}; rows: {list(ROWS)}")
    sizes = QUICK if args.quick else FULL
    repeat = 1 if args.quick and args.repeat == 3 else args.repeat
    out = args.out or (QUICK_OUT if args.quick else DEFAULT_OUT)
    command = " ".join(shlex.quote(a) for a in ["bench/performance_report.py",
                                                *(sys.argv[1:] if argv is None else argv)])
    info = machine()  # before the report is written: the tree as measured
    started = datetime.datetime.now(datetime.UTC)
    load_start = os.getloadavg()
    t0 = time.perf_counter()
    rows: list[Row] = []
    ran: list[str] = []
    with tempfile.TemporaryDirectory(prefix="clothlayer-perf-") as tmpdir:
        for name, fn in ROWS.items():
            if only and name not in only:
                continue
            ran.append(name)
            tmp = Path(tmpdir) / name
            tmp.mkdir()
            print(f"== {name} (load {os.getloadavg()[0]:.2f}, "
                  f"{(time.perf_counter() - t0) / 60:.1f} min in)", flush=True)
            new = guarded(STAGE_NAMES[name], partial(fn, sizes=sizes, repeat=repeat, tmp=tmp,
                                                     backend=args.backend))
            for r in new:
                print(f"   {r.stage}: {r.figure_text or r.error} -> {r.result} "
                      f"({r.seconds:.0f} s)", flush=True)
            rows += new
    seconds = time.perf_counter() - t0
    text = render(rows, info, started, load_start, os.getloadavg(), seconds, command,
                  args.quick, repeat, ran)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    print(f"wrote {out} in {seconds / 60:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
