"""Simulation against synthesis: seconds per simulated frame over ms per synthesized frame.

For an A-line skirt at about 3k and 10k vertices on the default 13.7k-vertex Anny, walking at
30 fps: simulate ``--frames`` frames with newton's VBD solver (20 substeps; 3 iterations at 3k,
5 at 10k, the settings FACTS.md measured), train a model on that sequence, and synthesize the
same garment on the same motion. Prints one JSON object per size with both costs, their
ratio, and the simulation's penetration and stretch. Kernel compilation and the preroll's
set-up are excluded (one warm-up run first). Takes a few minutes.

Run: ``.venv/bin/python bench/bench_simulation.py [--frames 20]``.
"""

from __future__ import annotations

import argparse
import json

from _common import best_of

from clothlayer.body import load_body_model
from clothlayer.motion import WalkParameters, walk
from clothlayer.sequence import BodySequence, Dataset, Sequence
from clothlayer.simulation import MATERIAL_PRESETS, simulate_garment, sized_skirt
from clothlayer.synthesis import synthesize
from clothlayer.training import TrainingConfig, train_model

#: (rings, around, iterations): about 3k and 10k cloth vertices.
SIZES = ((50, 60, 3), (100, 100, 5))


def run(frames: int, rings: int, around: int, iterations: int) -> dict[str, object]:
    body = load_body_model("anny:anny")
    rest = body.rest_vertices({})
    skirt = sized_skirt(body, rest, length=0.45, width=1.8, n_rings=rings, n_around=around)
    pose, translation = walk(body.joint_names, frames, 30.0, WalkParameters(speed=1.0))
    result = simulate_garment(body, skirt, pose=pose, translation=translation, fps=30.0,
                              material=MATERIAL_PRESETS["cotton"], substeps=20,
                              iterations=iterations, preroll_frames=5)
    seq = Sequence("sim", result.clothing, BodySequence({}, pose, translation, model=body.name))
    model = train_model(Dataset((seq,)), TrainingConfig(n_components=min(40, frames - 1),
                                                        test_fraction=0.0, max_iterations=200))
    synthesize(model, pose=pose[:2], translation=translation[:2])  # warm caches
    t_synth = best_of(lambda: synthesize(model, pose=pose, translation=translation)) / frames
    report = result.report()
    return {
        "cloth_vertices": skirt.n_vertices, "body_vertices": body.n_vertices,
        "frames": frames, "substeps": 20, "iterations": iterations,
        "sim_s_per_frame": round(result.seconds_per_frame, 3),
        "synth_ms_per_frame": round(1000 * t_synth, 3),
        "ratio_sim_over_synth": round(result.seconds_per_frame / t_synth),
        "penetration_mm_max": round(report["penetration_mm_max"], 2),
        "inside_fraction_mean": round(report["inside_fraction_mean"], 4),
        "stretch_mean": round(report["stretch_mean"], 4),
        "stretch_max": round(report["stretch_max"], 4),
    }


def warm_up() -> None:
    """Compile the simulation's kernels outside the timings (a tiny skirt, two frames)."""
    body = load_body_model("anny:anny")
    rest = body.rest_vertices({})
    tiny = sized_skirt(body, rest, n_rings=4, n_around=16)
    pose, translation = walk(body.joint_names, 2, 30.0)
    simulate_garment(body, tiny, pose=pose, translation=translation, preroll_frames=1,
                     substeps=1, iterations=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args()
    warm_up()
    for rings, around, iterations in SIZES:
        print(json.dumps(run(args.frames, rings, around, iterations)), flush=True)


if __name__ == "__main__":
    main()
