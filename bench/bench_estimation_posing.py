"""Benchmark the estimation's posing: Anny's own forward kinematics and skinning against the
blend collapsed onto the fitted bones (:meth:`clothlayer.estimation.objective._Objective.vertices`).

Run with ``.venv/bin/python bench/bench_estimation_posing.py``. Every optimiser step of the body
estimation poses the body and differentiates through it. Anny's chain runs over all of its joints
(104 on the fitting topology, 17 levels) and blends all of them per vertex; the estimation fits 21
bones and the rest keep their rest rotation, so the collapsed blend chains the fitted bones only
and blends ``(V, 21)``. The table gives one forward and backward pass, ms (median of
``REPEATS`` rounds, the two alternated within each round), on one frame (the tracking) and on 24
(a smoothing chunk), with 1 and 2 torch threads, the ratio, and the largest difference of the
posed vertices. The machine's load is printed.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REPEATS = 5
CALLS = 20


def main() -> int:
    """Print the table."""
    import torch

    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation.objective import _hand_weight, _Objective
    from clothlayer.estimation.options import EstimationOptions
    from clothlayer.estimation.pipeline import FIT_TOPOLOGY

    body = load_body_model(f"anny:{FIT_TOPOLOGY}")
    rng = np.random.default_rng(0)
    cloth = rng.normal(size=(1, 50, 3))
    obj = _Objective(body, cloth, cloth, EstimationOptions(), _hand_weight(body), None)
    rest = obj.rest(torch.from_numpy(rng.normal(size=len(body.shape_names))))

    def anny(pose: Any, trans: Any) -> Any:
        b = pose.shape[0]
        transforms, _ = obj.bone_transforms(pose, trans, rest)
        blended = (obj.dense_weights @ transforms[..., :3, :].reshape(b, obj.n_joints, 12))
        blended = blended.reshape(b, -1, 3, 4)
        return (blended[..., :3] @ rest[0][0][None, :, :, None])[..., 0] + blended[..., 3]

    def collapsed(pose: Any, trans: Any) -> Any:
        return obj.vertices(pose, trans, rest)

    def timed(f: Callable[[Any, Any], Any], pose: Any, trans: Any) -> float:
        start = time.perf_counter()
        for _ in range(CALLS):
            f(pose, trans).sum().backward()
        return (time.perf_counter() - start) / CALLS * 1e3

    print(f"# posing {body.name} ({body.n_vertices} vertices, {body.n_joints} joints, "
          f"{len(obj.bones)} fitted), load {os.getloadavg()[0]:.2f}")
    print("| threads | frames | Anny's chain, ms | collapsed, ms | ratio | max difference, m |")
    print("|---|---|---|---|---|---|")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        for frames in (1, 24):
            pose = torch.from_numpy(rng.normal(scale=0.4, size=(frames, len(obj.bones), 3)))
            pose.requires_grad_()
            trans = torch.from_numpy(rng.normal(size=(frames, 3)))
            with torch.no_grad():
                diff = float((anny(pose, trans) - collapsed(pose, trans)).abs().max())
            a, c = [], []
            for _ in range(REPEATS):
                a.append(timed(anny, pose, trans))
                c.append(timed(collapsed, pose, trans))
            ma, mc = statistics.median(a), statistics.median(c)
            print(f"| {threads} | {frames} | {ma:.2f} | {mc:.2f} | {ma / mc:.1f}x | {diff:.1e} |")
    print(f"load after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
