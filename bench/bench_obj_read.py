"""Benchmark: reading a zip of per-frame OBJs with clothlayer vs trimesh, frame by frame.

Reads ``../shared/data/capture/crane_obj.zip`` (relative to the repository) with
``clothlayer.formats.read_mesh_sequence`` and with
``trimesh.load(file_obj, file_type="obj", process=False)`` on each member, checks that the
positions are identical (``np.array_equal``), and prints the seconds and the speed-up, both end
to end (decompression included) and for parsing alone (members decompressed beforehand).

Run: ``.venv/bin/python bench/bench_obj_read.py`` (target: >= 5x end to end).
"""

from __future__ import annotations

import io
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import trimesh

from clothlayer.formats import read_mesh_sequence
from clothlayer.formats.archive import natural_key
from clothlayer.formats.obj import parse_obj, parse_obj_vertices

REPEATS = 2
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "capture" / "crane_obj.zip"


def _trimesh_frames(zf: zipfile.ZipFile, names: list[str]) -> np.ndarray:
    frames = []
    for name in names:  # the reference reader, one member at a time
        mesh = trimesh.load(io.BytesIO(zf.read(name)), file_type="obj", process=False)
        frames.append(np.asarray(mesh.vertices))
    return np.stack(frames)


def main() -> int:
    """Run the benchmark and print a table; return a process exit code."""
    path = DATA.resolve() if DATA.exists() else DATA
    if not DATA.exists():
        print(f"skipped: {path} is absent (needs the shared capture data)")
        return 0
    with zipfile.ZipFile(DATA) as zf:
        names = sorted((n for n in zf.namelist() if n.endswith(".obj")), key=natural_key)

        # alternate the two readers and keep each one's best run: the machine is shared,
        # and a burst of load during one run would otherwise skew the ratio
        t_ours = t_ref = float("inf")
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            ours = read_mesh_sequence(DATA)
            t_ours = min(t_ours, time.perf_counter() - t0)
            t0 = time.perf_counter()
            ref = _trimesh_frames(zf, names)
            t_ref = min(t_ref, time.perf_counter() - t0)

        assert np.array_equal(ours.vertices, ref), "clothlayer and trimesh positions differ"

        blobs = [zf.read(n) for n in names]
    n = ours.n_vertices
    t0 = time.perf_counter()
    first = parse_obj(blobs[0])
    fast = [parse_obj_vertices(b, n) for b in blobs[1:]]
    t_parse = time.perf_counter() - t0
    assert all(f is not None for f in fast)
    assert np.array_equal(np.stack([first.vertices] + [f.vertices for f in fast if f]), ref)
    t0 = time.perf_counter()
    for b in blobs:
        trimesh.load(io.BytesIO(b), file_type="obj", process=False)
    t_ref_parse = time.perf_counter() - t0

    frames = len(names)
    print(f"{path.name}: {frames} frames x {n} vertices, {len(first.faces)} faces "
          "(positions identical: yes)")
    print(f"{'reader':<46}{'seconds':>9}{'ms/frame':>10}{'speed-up':>10}")
    rows = [
        ("trimesh.load(process=False), zip read + parse", t_ref, t_ref),
        ("clothlayer read_mesh_sequence (end to end)", t_ours, t_ref),
        ("trimesh.load, parse only", t_ref_parse, t_ref_parse),
        ("clothlayer full + fast path, parse only", t_parse, t_ref_parse),
    ]
    for label, seconds, base in rows:
        print(f"{label:<46}{seconds:>9.3f}{1e3 * seconds / frames:>10.2f}"
              f"{base / seconds:>9.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
