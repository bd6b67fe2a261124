"""Bounded extrapolation, the collision pass and the quality report, measured (issue 20, 2-5).

A skirt model trained on four procedural walks is driven by a walk like them, a turning walk
it never saw, and (when ``../shared`` holds it) CMU clip 131_01. For each, in the same run:

- the fastest garment vertex between two frames, free and bounded, against the training's;
- penetration before and after the collision pass (deepest vertex, share deeper than 2 mm);
- jitter (mean second difference) against the training data's, and the motion's own (the mean
  garment carried by the body through the same frames);
- time per frame of the synthesis with the collision pass and without it (the quality report's
  inside test runs in both), and the ratio;
- the inside test alone on the free network's garment (the deepest): every vertex queried
  unbounded against the two-pass test the synthesis uses, and whether they find the same
  vertices inside at the same depths.

Run: ``.venv/bin/python bench/bench_synthesis_quality.py [--topology anny]`` (default the
1,229-vertex body the tests use).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from _common import SHARED

from clothlayer.body import load_body_model
from clothlayer.model import ClothingModel
from clothlayer.motion import WalkParameters, read_bvh, resample_motion, walk
from clothlayer.simulation import unique_edges
from clothlayer.synthesis import SynthesisResult, synthesize
from clothlayer.synthesis.collision import BodySurface
from clothlayer.synthetic import generate_dataset
from clothlayer.training import TrainingConfig, train_model
from clothlayer.typed import FloatArray


def _timed(model: ClothingModel, pose: FloatArray, trans: FloatArray, options: dict[str, Any]
           ) -> tuple[SynthesisResult, float]:
    """The result and the best wall time of three runs (the machine is shared)."""
    best, result = float("inf"), None
    for _ in range(3):
        started = time.perf_counter()
        result = synthesize(model, pose=pose, translation=trans, **options)
        best = min(best, time.perf_counter() - started)
    assert result is not None
    return result, best


def _inside_test(model: ClothingModel, pose: FloatArray, trans: FloatArray) -> str:
    """Unbounded query of every vertex against the two-pass test, on the free network's
    garment: ms/frame of each and whether they agree."""
    result = synthesize(model, pose=pose, translation=trans, extrapolation="free",
                        resolve_collisions=False, include_body=True)
    assert result.body is not None
    garment, edges = result.clothing.vertices, unique_edges(model.faces)
    surface = BodySurface(result.body.vertices, result.body.faces)
    seconds = {}
    for mode, chosen in (("full", None), ("pre-tested", edges)):
        best = float("inf")
        for _ in range(3):
            started = time.perf_counter()
            query = surface.query(garment, edges=chosen)
            best = min(best, time.perf_counter() - started)
        seconds[mode] = best
        if chosen is None:
            full = query
    same = (np.array_equal(full.signed_distance < 0, query.signed_distance < 0)
            and np.array_equal(full.depth_mm, query.depth_mm))
    per_frame = {k: 1000 * v / len(pose) for k, v in seconds.items()}
    return (f"inside test (free): full query {per_frame['full']:.2f} ms/frame, pre-tested "
            f"{per_frame['pre-tested']:.2f} ({seconds['full'] / seconds['pre-tested']:.1f}x); "
            f"{100 * (full.signed_distance < 0).mean():.2f} % of vertex-frames inside, the same "
            f"vertices at the same depths: {same}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--topology", default="notoes_collapse10pc")
    parser.add_argument("--frames", type=int, default=150)
    args = parser.parse_args()
    dataset = generate_dataset(n_sequences=4, n_frames=80, topology=args.topology, seed=1)
    model = train_model(dataset, TrainingConfig(n_components=20))
    body = load_body_model(model.body_model)
    env = model.training_envelope()
    assert env.max_vertex_speed is not None and env.jitter_mm is not None
    print(f"model: {model.n_vertices} garment vertices, body {body.name} "
          f"({body.n_vertices} vertices); training: fastest vertex {env.max_vertex_speed:.2f} "
          f"m/s, jitter {env.jitter_mm:.2f} mm, longest edge {env.stretch_max:.2f}x its median")
    n = args.frames
    motions = {
        "walk like training": walk(body.joint_names, n, 30.0, WalkParameters(speed=1.1,
                                                                              phase=1.0)),
        "turning walk": walk(body.joint_names, n, 30.0,
                             WalkParameters(speed=0.5, cadence=0.6, twist=0.5, turn_rate=1.0)),
    }
    clip = SHARED / "data/motion/cmu/scaled_131_01.bvh"
    if clip.is_file():
        bvh = resample_motion(read_bvh(clip.read_bytes()), 30.0)
        motions["CMU 131_01"] = (bvh.pose[:n], bvh.translation[:n])
    header = (f"{'motion':<20}{'mode':<18}{'max speed m/s':>14}{'pen. max mm':>12}"
              f"{'> 2 mm %':>10}{'jitter mm':>10}{'motion jit.':>12}{'stretch max':>12}"
              f"{'ms/frame':>10}  verdict")
    print(header)
    for name, (pose, trans) in motions.items():
        runs = {
            "free, no push": dict(extrapolation="free", resolve_collisions=False),
            "bounded, no push": dict(extrapolation="bounded", resolve_collisions=False),
            "bounded + push": dict(extrapolation="bounded", resolve_collisions=True),
        }
        seconds = {}
        for mode, options in runs.items():
            result, seconds[mode] = _timed(model, pose, trans, options)
            q = result.quality
            assert q is not None
            print(f"{name:<20}{mode:<18}{q.max_vertex_speed:>14.2f}{q.penetration_max_mm:>12.1f}"
                  f"{100 * q.penetration_share:>10.2f}{q.jitter_mm:>10.2f}"
                  f"{q.motion_jitter_mm:>12.2f}{q.stretch_max:>12.2f}"
                  f"{1000 * seconds[mode] / len(pose):>10.1f}  {q.verdict}")
        ratio = seconds["bounded + push"] / seconds["bounded, no push"]
        print(f"{'':<20}collision pass: {ratio:.2f}x the time of the synthesis without it "
              f"({1000 * (seconds['bounded + push'] - seconds['bounded, no push']) / len(pose):.1f}"
              f" ms/frame)")
        print(f"{'':<20}{_inside_test(model, pose, trans)}")


if __name__ == "__main__":
    main()
