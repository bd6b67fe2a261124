"""Synthesis throughput for a 10k-vertex garment with 100 components, after loading.

Prints frames per second of :func:`clothlayer.synthesis.synthesize` (γ -> coefficients ->
offsets -> reposed garment -> collision pass -> quality report), without the collision pass,
and, measured in the same run, of the bound: one matrix product of
the same shape as the PCA decoding, ``(T, 100) @ (100, 3 n_C)``. Encoding (training) is
excluded. Then the inside test alone on the synthesized garment's first frames, every vertex
queried unbounded against the two-pass test the synthesis uses (``BodySurface.query`` with the
garment's edges), and whether they find the same vertices inside at the same depths.
Run: ``.venv/bin/python bench/bench_synthesis.py``.

With ``--against CHECKOUT`` (a folder holding another version's ``clothlayer/``, e.g. from
``git archive <rev> clothlayer | tar -x -C DIR``): the same model and motion synthesized by this
checkout's library and by that one, alternated (other, this, other, ...) ``--repeat`` times, each
run in a fresh process with that checkout first on ``sys.path``: seconds of ``synthesize()``,
and of its collision pass (``BodySurface`` + the two-pass query + ``push_out`` on the unresolved
garment) and bounds (``predict_coefficients`` bounded) measured alone, the largest difference
between the two garments, and the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The library checkout a ``--run`` child imports, ahead of this one.
CODE_ENV = "CLOTHLAYER_BENCH_CODE"
if os.environ.get(CODE_ENV):
    sys.path.insert(0, os.environ[CODE_ENV])

import numpy as np  # noqa: E402
from _common import best_of, dense_skirt  # noqa: E402

from clothlayer.body import load_body_model  # noqa: E402
from clothlayer.motion import WalkParameters, walk  # noqa: E402
from clothlayer.sequence import Dataset  # noqa: E402
from clothlayer.simulation import unique_edges  # noqa: E402
from clothlayer.synthesis import synthesize  # noqa: E402
from clothlayer.synthesis.collision import BodySurface  # noqa: E402
from clothlayer.synthetic import generate_sequence, training_motions  # noqa: E402
from clothlayer.training import TrainingConfig, train_model  # noqa: E402


def synthesis_case(n_frames: int = 1000, n_components: int = 100, n_rings: int = 100,
                   n_around: int = 100):  # type: ignore[no-untyped-def]
    """The benchmark's model and motion: a ``n_rings * n_around``-vertex skirt on Anny trained
    with ``n_components`` components, and an ``n_frames``-frame walk.

    Returns ``(model, body, pose, translation)``."""
    body = load_body_model("anny:anny")
    binding = dense_skirt(body, n_rings, n_around)
    rng = np.random.default_rng(0)
    seqs = []
    for i, m in enumerate(training_motions(4, seed=0)):
        seq = generate_sequence(body, binding, name=f"w{i}", n_frames=40, motion=m).sequence
        # 0.5 mm capture noise so the subspace really has 100 components to decode
        noisy = seq.clothing.with_vertices(
            seq.clothing.vertices + rng.normal(scale=5e-4, size=seq.clothing.vertices.shape))
        seqs.append(type(seq)(seq.name, noisy, seq.body))
    model = train_model(Dataset(tuple(seqs)), TrainingConfig(
        n_components=n_components, test_fraction=0.0, max_iterations=100))
    pose, translation = walk(body.joint_names, n_frames, 30.0, WalkParameters(speed=1.2))
    return model, body, pose, translation


def main() -> None:
    n_frames = 1000
    model, body, pose, translation = synthesis_case(n_frames)
    k = model.pca.n_components_
    synthesize(model, pose=pose[:10], translation=translation[:10])  # warm caches
    t_synth = best_of(lambda: synthesize(model, pose=pose, translation=translation))
    t_no_push = best_of(lambda: synthesize(model, pose=pose, translation=translation,
                                           resolve_collisions=False))
    t_fk = best_of(lambda: body.joint_transforms({}, pose, translation, float32=True))
    coeffs = np.random.default_rng(0).normal(size=(n_frames, k))
    comps = model.pca.components_
    t_matmul = best_of(lambda: coeffs @ comps)
    print(f"garment: {model.n_vertices} vertices, {k} components, {n_frames} frames")
    print(f"{'step':<40}{'seconds':>10}{'frames/s':>12}")
    print(f"{'synthesize (all steps)':<40}{t_synth:>10.3f}{n_frames / t_synth:>12.0f}")
    print(f"{'  without the collision pass':<40}{t_no_push:>10.3f}"
          f"{n_frames / t_no_push:>12.0f}")
    print(f"{'  of which body kinematics (FK, float32)':<40}{t_fk:>10.3f}{n_frames / t_fk:>12.0f}")
    garment = t_synth - t_fk
    print(f"{'  garment (gamma->coeffs->offsets->LBS)':<40}{garment:>10.3f}"
          f"{n_frames / garment:>12.0f}")
    print(f"{'bound: one (T,k)@(k,3n) product':<40}{t_matmul:>10.3f}{n_frames / t_matmul:>12.0f}")
    print(f"ratio synthesis / bound: {t_synth / t_matmul:.1f}x the time of one product "
          f"(target: >= 1000 frames/s)")
    inside_test(model, body, pose, translation)


def inside_test(model, body, pose, translation, n_frames: int = 100) -> None:  # type: ignore[no-untyped-def]
    """The inside test alone: unbounded on every vertex against the two-pass test."""
    result = synthesize(model, pose=pose[:n_frames], translation=translation[:n_frames],
                        resolve_collisions=False, include_body=True)
    assert result.body is not None
    garment = result.clothing.vertices
    surface = BodySurface(result.body.vertices, body.faces)
    edges = unique_edges(model.faces)
    full = surface.query(garment)
    fast = surface.query(garment, edges=edges)
    t_full = best_of(lambda: surface.query(garment), repeat=1)  # the machine is shared
    t_fast = best_of(lambda: surface.query(garment, edges=edges))
    same = (np.array_equal(full.signed_distance < 0, fast.signed_distance < 0)
            and np.array_equal(full.depth_mm, fast.depth_mm))
    print(f"inside test, {n_frames} frames ({int((full.signed_distance < 0).sum())} vertex-frames "
          f"inside):")
    print(f"{'  full query (every vertex unbounded)':<40}{1000 * t_full / n_frames:>10.2f}"
          " ms/frame")
    print(f"{'  pre-tested (two passes)':<40}{1000 * t_fast / n_frames:>10.2f} ms/frame"
          f"  ({t_full / t_fast:.1f}x faster; "
          f"{100 * np.isnan(fast.nearest[..., 0]).mean():.2f} % of vertex-frames proved "
          f"outside without their closest point)")
    print(f"  same vertices inside at the same depths: {same}")


def child_run(folder: Path, out: Path) -> None:
    """One ``--against`` run: this process's library on the saved model and motion."""
    from clothlayer.model import ClothingModel
    from clothlayer.synthesis.bounds import predict_coefficients
    from clothlayer.synthesis.collision import push_out
    from clothlayer.synthesis.pipeline import RANGE_TOLERANCE
    from clothlayer.training import model_inputs

    model = ClothingModel.load(folder / "model")
    motion = np.load(folder / "motion.npz")
    pose, translation = motion["pose"], motion["translation"]
    synthesize(model, pose=pose[:10], translation=translation[:10])  # warm caches
    t0 = time.perf_counter()
    result = synthesize(model, pose=pose, translation=translation)
    seconds = time.perf_counter() - t0
    raw = synthesize(model, pose=pose, translation=translation, resolve_collisions=False,
                     include_body=True)
    assert raw.body is not None
    body = load_body_model(model.body_model)
    t0 = time.perf_counter()
    surface = BodySurface(raw.body.vertices, body.faces)
    query = surface.query(raw.clothing.vertices, edges=unique_edges(model.faces))
    push_out(raw.clothing.vertices, model.faces, surface, query=query)
    collision = time.perf_counter() - t0
    inputs = model_inputs(model, pose, translation, 30.0, {})
    t0 = time.perf_counter()
    predict_coefficients(model, inputs, "bounded", RANGE_TOLERANCE)
    bounds = time.perf_counter() - t0
    np.save(out, result.clothing.vertices)
    print(json.dumps({"seconds": seconds, "collision": collision, "bounds": bounds,
                      "library": str(Path(sys.modules["clothlayer"].__file__).parent)}))


def against(other: Path, repeat: int) -> None:
    """This checkout against ``other``, alternated in fresh processes."""
    here = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        model, _, pose, translation = synthesis_case()
        model.save(folder / "model")
        np.savez(folder / "motion.npz", pose=pose, translation=translation)
        checkouts = {"other": other.resolve(), "this": here}
        runs: dict[str, list[dict[str, float]]] = {k: [] for k in checkouts}
        print(f"garment: {model.n_vertices} vertices, {model.pca.n_components_} components, "
              f"{len(pose)} frames; this ({here}) against other ({other})")
        print("| checkout | run | synthesize s | collision pass s | bounds s | load |")
        print("|---|---|---|---|---|---|")
        for run in range(repeat):
            for name, root in checkouts.items():
                env = {**os.environ, CODE_ENV: str(root)}
                load = os.getloadavg()[0]
                out = subprocess.run(
                    [sys.executable, str(Path(__file__).resolve()), "--run", str(folder),
                     str(folder / f"{name}.npy")], env=env, check=True, capture_output=True,
                    text=True).stdout
                r = json.loads(out.strip().splitlines()[-1])
                if not r["library"].startswith(str(root)):
                    raise RuntimeError(f"{name} imported {r['library']}, not {root}")
                runs[name].append(r)
                print(f"| {name} | {run + 1} | {r['seconds']:.2f} | {r['collision']:.2f} | "
                      f"{r['bounds']:.3f} | {load:.2f} |")
        diff = np.abs(np.load(folder / "this.npy") - np.load(folder / "other.npy")).max()
    med = {k: {f: statistics.median(r[f] for r in v) for f in ("seconds", "collision", "bounds")}
           for k, v in runs.items()}
    for f in ("seconds", "collision", "bounds"):
        print(f"{f}: medians other {med['other'][f]:.3f}, this {med['this'][f]:.3f} "
              f"({med['other'][f] / med['this'][f]:.2f}x)")
    print(f"largest difference between the two garments: {1000 * diff:.4f} mm")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", type=Path, default=None, metavar="CHECKOUT")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--run", nargs=2, type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.run:
        child_run(*args.run)
    elif args.against is not None:
        against(args.against, args.repeat)
    else:
        main()
