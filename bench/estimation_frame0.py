"""Frame 0 of the capture-like known-truth sequences, stage by stage: where the start goes wrong.

Run as ``.venv/bin/python bench/estimation_frame0.py [--only hull:dress@002_01] [--set k=v]``.

Builds each capture-like case of ``bench/known_truth_report.py`` (the same 20 frames and the
same template frame, so frame 0's surface is the report's), cached as ``.npz`` outside the
repository, then runs :func:`clothlayer.estimation.estimate_body` on frame 0 alone and prints
the vertex error per body region after each of frame 0's stages (facing, arms placed, frame 0
fitted) and at the end. The whole-sequence report's frame-0 error is within a few mm of
this one's (tracking, smoothing and containment move frame 0 little), at a fraction of its
time: the 14 cases took 17 minutes at load 3-4 (the report's 20 frames: 27-44 minutes). For
the open-hemmed cases, ``bench/frame0_report.py`` splits one case by body part.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import option_setting
from known_truth_report import HULL, _cases, build_case, regions


def capture_frame0(garment: str, clip: str, body: Any, full_body: Any, cache: Path,
                   frames: int = 20) -> tuple[Any, Any]:
    """Frame 0 of a capture-like case: its clothing ``MeshSequence`` and true vertices."""
    from clothlayer.known_truth import capture_like
    from clothlayer.sequence import MeshSequence

    path = cache / f"{garment.replace(':', '-')}@{clip}-f{frames}.npz"
    if not path.exists():
        seq, _, _ = build_case(garment, clip, body, full_body, frames, 4, 0, cache)
        cap = capture_like(seq, body, template_frame=None)
        cache.mkdir(parents=True, exist_ok=True)
        np.savez(path, vertices=cap.clothing.vertices[:1], faces=cap.clothing.faces,
                 truth=cap.truth_vertices[:1])
    with np.load(path, allow_pickle=False) as data:
        cloth = MeshSequence(np.asarray(data["vertices"]), np.asarray(data["faces"]), fps=30.0,
                             source=f"{garment}@{clip}")
        return cloth, np.asarray(data["truth"])[0]


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation import EstimationOptions, estimate_body

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated garment@motion cases")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache/clothlayer/frame0")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here too")
    args = ap.parse_args(argv)
    options = EstimationOptions()
    options = dataclasses.replace(options, **dict(option_setting(options, s) for s in args.set))
    body = load_body_model("anny:notoes_collapse10pc")
    full_body = load_body_model("anny:anny-full")
    masks = regions(body)
    cases = _cases(False, "capture-like")
    if args.only:
        wanted = set(args.only.split(","))
        cases = [(g, c) for g, c in cases if f"{g}@{c}" in wanted or g in wanted]
    names = list(masks)
    print(f"| case | stage | all | {' | '.join(names)} |", flush=True)
    print(f"|---|---|---:|{'---:|' * len(names)}", flush=True)
    out: dict[str, Any] = {}
    totals: dict[str, list[float]] = {}
    started = time.perf_counter()
    for g, c in cases:
        assert g.startswith(HULL)
        cloth, truth = capture_frame0(g, c, body, full_body, args.cache)
        est = estimate_body(cloth, body, options)
        rows = {}
        for stage, v in {**est.frame0_stages, "final": est.vertices[0]}.items():
            err = np.linalg.norm(v - truth, axis=-1) * 1000
            rows[stage] = {"all": float(err.mean()),
                           **{r: float(err[m].mean()) for r, m in masks.items() if m.any()}}
            totals.setdefault(stage, []).append(rows[stage]["all"])
            print(f"| {g}@{c} | {stage} | {rows[stage]['all']:.1f} | "
                  + " | ".join(f"{rows[stage].get(r, float('nan')):.1f}" for r in names)
                  + " |", flush=True)
        out[f"{g}@{c}"] = {"stages": rows, "seconds": est.seconds,
                           "outside": float(est.outside_fraction[0])}
    for stage, vals in totals.items():
        print(f"mean over {len(vals)} cases, {stage}: {np.mean(vals):.1f} mm "
              f"(under 35 mm: {sum(v < 35 for v in vals)})")
    print(f"{time.perf_counter() - started:.0f} s")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
