"""Frame 0 of one known-truth sequence, stage by stage and body part by body part.

Run as ``.venv/bin/python bench/frame0_report.py male_worksuit01@scaled_131_01
[--frames 1] [--set init_iterations=240] [--set hand_weight=1]``.

The known-truth report (``bench/known_truth_report.py``) prints frame 0's error after each
stage of the initialisation for the whole body, the hands and the arms; this splits it into
each side's upper arm, forearm and hand, and the legs and feet, for one sequence and any
estimation options (``--set name=value`` for any of ``EstimationOptions``' fields, the
service's defaults otherwise; every other value is a constant of the estimation, changed in its
module). The estimation is deterministic on one machine, so two invocations that differ in one
option or constant isolate its effect (about 40 s for one frame on the small topology).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import option_setting
from known_truth_report import build_case

#: Body parts by the dominant skinning bone of a vertex: name -> bone-name prefixes.
PARTS = {"upper arm": ("clavicle", "shoulder", "upperarm"), "forearm": ("lowerarm",),
         "hand": ("wrist", "finger", "metacarpal")}


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation import EstimationOptions, estimate_body
    from clothlayer.known_truth import dressed_capture, garment_bones

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", help="garment@motion, as in the known-truth report")
    ap.add_argument("--frames", type=int, default=1)
    ap.add_argument("--every", type=int, default=1, help="rows of the per-frame table")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    args = ap.parse_args(argv)
    garment, clip = args.case.split("@")
    body = load_body_model("anny:notoes_collapse10pc")
    report = EstimationOptions()
    options = dataclasses.replace(report, **dict(option_setting(report, s) for s in args.set))
    seq, binding, gbody = build_case(garment, clip, body, load_body_model("anny:anny-full"),
                                     args.frames, 4, 0)
    capture = dressed_capture(seq, body, covers=garment_bones(binding, gbody))
    started = time.perf_counter()
    est = estimate_body(capture.clothing, body, options)
    names = np.asarray(body.joint_names)[body.dominant_joints()]
    masks = {f"{side}.{part}": np.array([n.startswith(prefixes) and n.endswith(f".{side}")
                                         for n in names])
             for side in "LR" for part, prefixes in PARTS.items()}
    masks["legs"] = np.array([n.startswith(("upperleg", "lowerleg")) for n in names])
    masks["feet"] = np.array([n.startswith(("foot", "toe")) for n in names])
    print(f"{args.case}, {args.frames} frame(s), options changed: {args.set or 'none'}; "
          f"estimation {time.perf_counter() - started:.0f} s")
    for line in est.log:
        if line.startswith(("arms: ", "init: frame 0")):
            print(f"  {line}")

    def table(title: str, first: str, rows: dict[str, np.ndarray]) -> None:
        """Mean error (mm) of the whole body and of each part, one row per entry."""
        print(title)
        print(first.ljust(16) + "all".rjust(7) + "".join(k.rjust(12) for k in masks))
        for label, e in rows.items():
            print(label.ljust(16) + f"{e.mean():7.1f}"
                  + "".join(f"{e[m].mean():12.1f}" for m in masks.values()))

    table("frame-0 vertex error, mm", "stage",
          {stage: np.linalg.norm(v - capture.truth_vertices[0], axis=-1) * 1000
           for stage, v in {**est.frame0_stages, "final": est.vertices[0]}.items()})
    err = np.linalg.norm(est.vertices - capture.truth_vertices, axis=-1) * 1000
    if args.frames > 1:
        table("per frame, vertex error, mm", "frame",
              {str(k): err[k] for k in range(0, args.frames, args.every)})
    print(f"sequence: {err.mean():.1f} mm mean over {args.frames} frame(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
