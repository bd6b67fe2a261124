"""Training a crane-sized case end to end: 175 frames of a 10k-vertex garment on Anny.

Prints the seconds of each stage (association, offsets, PCA, regression, evaluation) and of
the whole ``train_model`` call (target: under 60 s), beside a baseline measured in the same
run: one exact SVD of the same offset matrix (the cheapest thing any PCA-based method must
do). Run: ``.venv/bin/python bench/bench_training.py``.
"""

from __future__ import annotations

import time

import numpy as np
from _common import dense_skirt

from clothlayer.body import load_body_model
from clothlayer.motion import WalkParameters
from clothlayer.sequence import Dataset
from clothlayer.synthetic import generate_sequence
from clothlayer.training import TrainingConfig, train_model


def crane_sized_case(n_frames: int = 175, n_rings: int = 100,
                     n_around: int = 100):  # type: ignore[no-untyped-def]
    """The benchmark's body and sequence: ``n_frames`` of a ``n_rings * n_around``-vertex
    skirt on Anny, walking and turning. Returns ``(body, sequence)``."""
    body = load_body_model("anny:anny")
    binding = dense_skirt(body, n_rings, n_around)
    seq = generate_sequence(body, binding, name="crane_sized", n_frames=n_frames,
                            motion=WalkParameters(speed=1.2, turn_rate=0.2)).sequence
    return body, seq


def main() -> None:
    body, seq = crane_sized_case()
    stages: dict[str, float] = {}
    last = [time.perf_counter(), ""]

    def progress(stage: str, fraction: float) -> None:
        now = time.perf_counter()
        if stage != last[1]:
            if last[1]:
                stages[str(last[1])] = stages.get(str(last[1]), 0.0) + now - float(last[0])
            last[0], last[1] = now, stage

    t0 = time.perf_counter()
    model = train_model(Dataset((seq,)), TrainingConfig(n_components=40), progress=progress)
    total = time.perf_counter() - t0
    flat = seq.clothing.vertices.reshape(175, -1)
    t1 = time.perf_counter()
    np.linalg.svd(flat - flat.mean(0), full_matrices=False)
    t_svd = time.perf_counter() - t1
    print(f"case: {seq.clothing.n_frames} frames x {seq.clothing.n_vertices} clothing vertices, "
          f"body {body.n_vertices} vertices, 40 components")
    for stage, seconds in stages.items():
        print(f"  {stage:<14}{seconds:8.2f} s")
    print(f"train_model total: {total:.2f} s (target < 60 s); "
          f"E_train {model.manifest['metrics']['E_train_mm']:.2f} mm, "
          f"E_pred {model.manifest['metrics']['E_pred_mm']:.2f} mm")
    print(f"baseline, one exact SVD of the {flat.shape} matrix: {t_svd:.2f} s "
          f"(ratio {total / t_svd:.1f}x)")


if __name__ == "__main__":
    main()
