"""Synthesis throughput for a 10k-vertex garment with 100 components, after loading.

Prints frames per second of :func:`clothlayer.synthesis.synthesize` (γ -> coefficients ->
offsets -> reposed garment -> collision pass -> quality report), without the collision pass,
and, measured in the same run, of the bound: one matrix product of
the same shape as the PCA decoding, ``(T, 100) @ (100, 3 n_C)``. Encoding (training) is
excluded. Then the inside test alone on the synthesized garment's first frames, every vertex
queried unbounded against the two-pass test the synthesis uses (``BodySurface.query`` with the
garment's edges), and whether they find the same vertices inside at the same depths.
Run: ``.venv/bin/python bench/bench_synthesis.py``.
"""

from __future__ import annotations

import numpy as np
from _common import best_of, dense_skirt

from clothlayer.body import load_body_model
from clothlayer.motion import WalkParameters, walk
from clothlayer.sequence import Dataset
from clothlayer.simulation import unique_edges
from clothlayer.synthesis import synthesize
from clothlayer.synthesis.collision import BodySurface
from clothlayer.synthetic import generate_sequence, training_motions
from clothlayer.training import TrainingConfig, train_model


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
    t_fk = best_of(lambda: body.joint_transforms({}, pose, translation))
    coeffs = np.random.default_rng(0).normal(size=(n_frames, k))
    comps = model.pca.components_
    t_matmul = best_of(lambda: coeffs @ comps)
    print(f"garment: {model.n_vertices} vertices, {k} components, {n_frames} frames")
    print(f"{'step':<40}{'seconds':>10}{'frames/s':>12}")
    print(f"{'synthesize (all steps)':<40}{t_synth:>10.3f}{n_frames / t_synth:>12.0f}")
    print(f"{'  without the collision pass':<40}{t_no_push:>10.3f}"
          f"{n_frames / t_no_push:>12.0f}")
    print(f"{'  of which body kinematics (anny FK)':<40}{t_fk:>10.3f}{n_frames / t_fk:>12.0f}")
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


if __name__ == "__main__":
    main()
