"""Benchmark: sparse + fuzzy association of ~10k clothing vertices to Anny's 13.7k-vertex body.

Run as ``.venv/bin/python bench/bench_association.py``. Prints seconds for the sparse step (ray
casting), the fuzzy step (geodesic kernels, sparse product, top-k, fallbacks) and the total, for
two garments — a tight shirt (an outward offset of the torso, subdivided) and a dense flared skirt
whose hem no kernel reaches — and, measured in the same run on the same inputs, the cheapest
possible association (a KD-tree nearest body vertex per clothing vertex) as the ratio's baseline.
The first call compiles warp's ray kernel (cached on disk afterwards); it is warmed up first and
not timed.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("ANNY_CACHE_DIR", os.path.expanduser("~/.cache/clothlayer/anny"))
os.environ.setdefault("WARP_CACHE_PATH", os.path.expanduser("~/.cache/clothlayer/warp"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from clothlayer import association

REPEATS = 3


def load_body() -> tuple[np.ndarray, np.ndarray]:
    import anny
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    model = anny.Anny(topology="anny")
    rest = model(pose_parameters=None, phenotype_kwargs={})
    vertices = rest["rest_vertices"][0].numpy().astype(np.float64)
    return vertices, model.get_triangular_faces().numpy().astype(np.int64)


def shirt(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Torso, hips and thighs offset 1.5 cm outward, subdivided once (about 10k vertices)."""
    inside = (vertices[:, 2] > -0.45) & (vertices[:, 2] < 0.55) & (np.abs(vertices[:, 0]) < 0.24)
    keep = inside[faces].all(axis=1)
    used, local = np.unique(faces[keep], return_inverse=True)
    normals = association.vertex_normals(vertices, faces)
    cloth = vertices[used] + 0.015 * normals[used]
    v, f = trimesh.remesh.subdivide(cloth, local.reshape(-1, 3))
    return np.asarray(v), np.asarray(f, dtype=np.int64)


def skirt(n_rings: int = 100, n_around: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """A flared elliptic tube from the waist to below the knee (the test's skirt, denser)."""
    z = np.linspace(0.12, -0.5, n_rings)
    depth = 0.12 - z
    flare = 0.45 * np.maximum(depth - 0.15, 0.0) ** 1.5
    a, b = 0.18 + 0.12 * depth + flare, 0.13 + 0.12 * depth + flare
    theta = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    verts = np.stack(
        [
            a[:, None] * np.cos(theta)[None],
            -0.02 + b[:, None] * np.sin(theta)[None],
            np.repeat(z[:, None], n_around, axis=1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    r, c = np.arange(n_rings - 1)[:, None], np.arange(n_around)[None]
    v00, v01 = r * n_around + c, r * n_around + (c + 1) % n_around
    v10, v11 = v00 + n_around, v01 + n_around
    faces = np.concatenate(
        [np.stack([v00, v10, v11], -1).reshape(-1, 3), np.stack([v00, v11, v01], -1).reshape(-1, 3)]
    )
    return verts, faces


def best_of(fn, repeats: int = REPEATS) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    best, out = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def main() -> None:
    body_v, body_f = load_body()
    print(f"body: Anny 'anny' topology, {len(body_v)} vertices, {len(body_f)} triangles")
    print(f"cores: {os.cpu_count()}, best of {REPEATS} runs each\n")
    warm_v, warm_f = skirt(8, 16)
    association.sparse_association(warm_v, warm_f, body_v, body_f)  # compile / load the kernel
    header = (
        f"{'garment':<8} {'n_C':>6} {'pairs':>6} {'reached':>8} {'sparse s':>9} "
        f"{'fuzzy s':>8} {'total s':>8} {'kd-tree s':>10} {'ratio':>7}"
    )
    print(header)
    print("-" * len(header))
    for name, (cv, cf) in (("shirt", shirt(body_v, body_f)), ("skirt", skirt())):
        t_sparse, pairs = best_of(
            lambda cv=cv, cf=cf: association.sparse_association(cv, cf, body_v, body_f)
        )
        sc, sb = pairs  # type: ignore[misc]
        t_fuzzy, result = best_of(
            lambda cv=cv, cf=cf, sc=sc, sb=sb: association.fuzzy_association(
                cv, cf, body_v, body_f, sc, sb, n_f=4
            )
        )
        t_kd, _ = best_of(lambda cv=cv: cKDTree(body_v).query(cv, k=1))
        total = t_sparse + t_fuzzy
        reached = float(result.reached.mean())  # type: ignore[attr-defined]
        print(
            f"{name:<8} {len(cv):>6} {len(sc):>6} {reached:>8.1%} {t_sparse:>9.3f} "
            f"{t_fuzzy:>8.3f} {total:>8.3f} {t_kd:>10.4f} {total / t_kd:>6.0f}x"
        )


if __name__ == "__main__":
    main()
