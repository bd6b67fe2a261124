"""Benchmark OffsetPCA against scikit-learn's randomized PCA on offset-like matrices.

Run with ``.venv/bin/python bench/bench_pca.py``. For each matrix size, both estimators keep
k = 40 components; the table gives their mean vertex reconstruction error in mm on the training
data (the paper's Table 1 measure), the best-of-``REPEATS`` wall time of ``fit`` and the ratio,
and the peak of memory allocated during ``fit`` relative to the matrix size, as traced by
``tracemalloc`` (numpy and scipy allocate their arrays through Python's tracked allocator; the
input matrix itself, allocated before, is not counted; OpenBLAS's small internal buffers are not
seen). The timings run without tracing.

With ``--against CHECKOUT`` (a folder holding another version's ``clothlayer/subspace.py``, e.g.
from ``git archive <rev> clothlayer | tar -x -C DIR``), that version's ``OffsetPCA`` (default
solver) joins the interleaved runs as ``other auto``: before and after in one run.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.decomposition import PCA

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from clothlayer.subspace import OffsetPCA

K = 40
REPEATS = 3
SIZES = [(175, 10_002), (2_000, 10_000)]  # (frames, vertices): the crane capture, a larger set


def offset_matrix(n_frames: int, n_vertices: int, seed: int = 0) -> np.ndarray:
    """Cloth-like offsets in metres: a mean layer, 120 smooth modes with decaying weights
    (a slowly falling spectrum like Table 1's), and 0.1 mm of noise.

    Returns
    -------
    (n_frames, 3 * n_vertices) float64
    """
    rng = np.random.default_rng(seed)
    n_modes = 120
    t = np.linspace(0.0, 1.0, n_vertices)
    freq = rng.uniform(0.5, 12.0, (n_modes, 1, 3))
    phase = rng.uniform(0.0, 2 * np.pi, (n_modes, 1, 3))
    modes = np.sin(2 * np.pi * freq * t[None, :, None] + phase).reshape(n_modes, -1)
    weights = 0.03 / (1.0 + np.arange(n_modes)) ** 1.2
    coef = rng.standard_normal((n_frames, n_modes)) * weights
    mean = (0.02 + 0.01 * np.sin(5 * t))[:, None].repeat(3, axis=1).reshape(-1)
    X = coef @ modes
    X += mean
    X += 1e-4 * rng.standard_normal(X.shape)
    return X


def mean_vertex_error_mm(X: np.ndarray, mean: np.ndarray, comps: np.ndarray) -> float:
    """Mean over frames and vertices of the reconstruction error norm, in mm."""
    Xc = X - mean
    res = Xc - (Xc @ comps.T) @ comps
    return float(np.linalg.norm(res.reshape(X.shape[0], -1, 3), axis=2).mean() * 1e3)


def peak_bytes(fit: Callable[[], Any]) -> int:
    tracemalloc.start()
    tracemalloc.reset_peak()
    fit()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def main() -> None:
    print(f"OffsetPCA vs sklearn PCA(svd_solver='randomized'), k = {K}, best of {REPEATS}, "
          f"{os.cpu_count()} cores")
    header = (
        f"{'matrix':>16} {'estimator':>24} {'solver':>10} {'err mm':>8} {'fit s':>7} "
        f"{'t/t_sk':>7} {'peak/X':>7}"
    )
    print(header)
    print("-" * len(header))
    other = None
    if "--against" in sys.argv:
        checkout = Path(sys.argv[sys.argv.index("--against") + 1])
        other = other_pca(checkout)
        print(f"other: {checkout}")
    for n_frames, n_vertices in SIZES:
        bench_size(n_frames, n_vertices, other)

def other_pca(checkout: Path) -> Any:
    """``OffsetPCA`` of another checkout's ``clothlayer/subspace.py`` (its other imports are
    this checkout's)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "subspace_other", checkout / "clothlayer" / "subspace.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.OffsetPCA


def bench_size(n_frames: int, n_vertices: int, other: Any = None) -> None:
    """Print the table rows of one matrix size."""
    X = offset_matrix(n_frames, n_vertices)
    size = f"{X.shape[0]}x{X.shape[1]}"
    runs: list[tuple[str, Callable[[], Any]]] = [
        (
            "sklearn randomized",
            lambda: PCA(n_components=K, svd_solver="randomized", random_state=0).fit(X),
        ),
        ("OffsetPCA auto", lambda: OffsetPCA(K).fit(X)),
        ("OffsetPCA gram", lambda: OffsetPCA(K, solver="gram").fit(X)),
        ("OffsetPCA randomized", lambda: OffsetPCA(K, solver="randomized").fit(X)),
        ("OffsetPCA randomized32", lambda: OffsetPCA(K, solver="randomized32").fit(X)),
        ("OffsetPCA gram32", lambda: OffsetPCA(K, solver="gram32").fit(X)),
    ]
    if other is not None:
        runs.insert(1, ("other auto", lambda: other(K).fit(X)))
    # Repeats are interleaved (A B C D A B C D ...) so that load from other processes on a
    # shared machine hits every estimator alike; each keeps its best time.
    models: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "X.npy"
        np.save(path, X)
        mm = np.load(path, mmap_mode="r")
        runs.append(("OffsetPCA auto, memmap", lambda: OffsetPCA(K).fit(mm)))
        best = {name: np.inf for name, _ in runs}
        for _ in range(REPEATS):
            for name, fit in runs:
                t0 = time.perf_counter()
                models[name] = fit()
                best[name] = min(best[name], time.perf_counter() - t0)
        t_sk = best["sklearn randomized"]
        for name, fit in runs:
            peak = peak_bytes(fit)
            model = models[name]
            solver = getattr(model, "solver_", "")
            err = mean_vertex_error_mm(X, model.mean_, model.components_)
            print(
                f"{size:>16} {name:>24} {solver:>10} {err:8.4f} {best[name]:7.3f} "
                f"{best[name] / t_sk:7.2f} {peak / X.nbytes:7.2f}"
            )
    # Paper-style error curve (Table 1 rows 1 PC, 5 PC, 40 PC, All PC).
    full = OffsetPCA().fit(X) if n_frames <= 500 else OffsetPCA(K).fit(X)
    curve = full.error_curve(X, [1, 5, K, full.n_components_])
    cells = ", ".join(
        f"{k} PC {e:.2f}" for k, e in zip(curve["k"], curve["mean_error_mm"], strict=True)
    )
    print(f"{size:>16} error curve (mm): {cells}")
    print()


if __name__ == "__main__":
    main()
