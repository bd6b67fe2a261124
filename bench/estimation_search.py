"""Is frame 0's error the objective's or the search's? Frame 0 of capture-like known truth.

Run as ``.venv/bin/python bench/estimation_search.py [--only hull:dress@005_02,...]``.

For each case of ``bench/known_truth_report.py``'s capture-like set (frame 0's surface as in
``bench/estimation_frame0.py``, cached there), prints frame 0's objective (the estimation's
own, at full outside strength, without the arm placement's pull) and the vertex error by body
region at three points:

- ``estimate``: what :func:`clothlayer.estimation.estimate_body` fits on frame 0 alone;
- ``truth``: the true pose restricted to the bones the estimation fits (the others, and the
  fingers, at rest), the true shape and translation;
- ``from truth``: frame 0's own fit (:func:`clothlayer.estimation.start.fit_frame0`) started
  from ``truth``.

When ``from truth`` ends near the truth with a lower objective than ``estimate``, the
objective prefers the truth and the estimate's error is the start's (a basin the search never
entered); when it drifts to a higher error at a lower loss than the truth's, the objective
itself is wrong there.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from known_truth_report import HULL, _cases, build_case, regions

#: Cases run by default: the two dresses under the dance, the worst frame-0 errors (December
#: 2026), and one skirt under a CMU take for contrast.
DEFAULT_CASES = ("hull:dress@005_02", "hull:sim-dress@005_02", "hull:skirt@scaled_131_01")


def _parameters(obj: Any, bodyseq: Any) -> tuple[Any, Any, Any]:
    """Frame 0 of a body sequence as the objective's parameters: the fitted bones' pose
    ``(1, J', 3)``, the translation ``(1, 3)`` and the shape logits ``(S,)``."""
    phen = np.clip([bodyseq.shape.get(n, 0.5) for n in obj.body.shape_names], 1e-6, 1 - 1e-6)
    return (np.asarray(bodyseq.pose)[:1][:, obj.bones], np.asarray(bodyseq.translation)[:1],
            np.log(phen / (1 - phen)))


def _row(case: str, at: str, obj: Any, body: Any, truth: Any, masks: dict[str, Any],
         p: Any, t: Any, lg: Any) -> str:
    """One table row: frame 0's objective at ``(p, t, lg)`` and its vertex error by region."""
    import torch

    from clothlayer.estimation.pipeline import _posed

    obj.nn_cache = None
    logits = torch.from_numpy(lg)
    with torch.no_grad():
        loss, _ = obj(np.array([0]), torch.from_numpy(p), torch.from_numpy(t), logits,
                      obj.rest(logits))
    err = np.linalg.norm(_posed(body, obj.bones, p, t, lg) - truth, axis=-1) * 1000
    return (f"| {case} | {at} | {float(loss):.4f} | {err.mean():.1f} | "
            + " | ".join(f"{err[m].mean():.1f}" for m in masks.values()) + " |")


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation import EstimationOptions, estimate_body
    from clothlayer.estimation.geometry import vertex_normals
    from clothlayer.estimation.objective import _hand_weight, _Objective
    from clothlayer.estimation.pipeline import fitting_body
    from clothlayer.estimation.start import fit_frame0
    from clothlayer.known_truth import capture_like
    from clothlayer.sequence import MeshSequence

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=",".join(DEFAULT_CASES),
                    help="comma-separated garment@motion cases (capture-like)")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache/clothlayer/frame0")
    args = ap.parse_args(argv)
    body = load_body_model("anny:notoes_collapse10pc")
    full_body = load_body_model("anny:anny-full")
    fit_body = fitting_body(body)
    masks = regions(body)
    options = EstimationOptions()
    wanted = set(args.only.split(","))
    cases = [(g, c) for g, c in _cases(False, "capture-like") if f"{g}@{c}" in wanted]
    print("| case | at | objective | all | " + " | ".join(masks) + " |")
    print("|---|---|---:|---:|" + "---:|" * len(masks))
    for g, c in cases:
        assert g.startswith(HULL)
        seq, _, _ = build_case(g, c, body, full_body, 20, 4, 0, args.cache)
        cap = capture_like(seq, body, template_frame=None)
        cloth = MeshSequence(cap.clothing.vertices[:1], cap.clothing.faces, fps=30.0,
                             source=f"{g}@{c}")
        truth = cap.truth_vertices[0]
        obj = _Objective(fit_body, cloth.vertices, vertex_normals(cloth.vertices, cloth.faces),
                         options, _hand_weight(fit_body, options.hand_weight), cloth.faces)
        f0 = np.array([0])

        case = f"{g}@{c}"
        fitted = _parameters(obj, estimate_body(cloth, body, options).body)
        print(_row(case, "estimate", obj, body, truth, masks, *fitted), flush=True)
        true_p, true_t, true_lg = _parameters(obj, seq.body)
        print(_row(case, "truth", obj, body, truth, masks, true_p, true_t, true_lg), flush=True)
        p, t, lg, _ = fit_frame0(obj, f0, true_p, true_t, true_lg, options)
        print(_row(case, "from truth", obj, body, truth, masks, p, t, lg), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
