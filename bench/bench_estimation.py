"""Benchmark body estimation end to end: torch threads, seconds per stage, and where the time goes.

Run with ``.venv/bin/python bench/bench_estimation.py [--profile-crane N]``.

1. The known-truth skirt of the CI test (8 frames of a procedural walk on the 1,229-vertex Anny,
   ``known_truth.dressed_capture``) estimated with ``EstimationOptions(threads=1)`` and
   ``threads=2``, alternated ``REPEATS`` times in this process (the first run of each also pays
   warm-up); seconds in all and per stage, the mean vertex error against the truth, and the
   machine's load before and after.
2. With ``--profile-crane N``: ``estimate_body`` on the first N frames of the crane capture under
   cProfile, and the share of the time spent in the correspondence refreshes
   (``_Objective._nearest``; of which warp's winding numbers), autograd's backward passes and the
   posing (``_Objective.vertices``). cProfile slows small calls down; the shares are what it sees.
3. With ``--crane N --against CHECKOUT``: ``estimate_body`` on crane's first N frames by this
   checkout's code and by another checkout's (e.g. a ``git worktree`` of main), alternated
   ``REPEATS`` times, each run in a fresh process (this script) with that checkout's library
   first on ``sys.path``:
   seconds in all and per stage, the share of body vertices outside, and the ratio of the
   medians. How a change to the estimation is timed on a noisy machine (the clothing sample:
   48 frames, 80.5-86.1 s against 63.0-65.4 s at load 1).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
#: The library checkout a ``--crane-run`` child imports (part 3), ahead of this one.
CODE_ENV = "CLOTHLAYER_BENCH_CODE"
if os.environ.get(CODE_ENV):
    sys.path.insert(0, os.environ[CODE_ENV])

REPEATS = 2


def threads_table() -> None:
    """Print part 1."""
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation import EstimationOptions, estimate_body
    from clothlayer.known_truth import dressed_capture
    from clothlayer.synthetic import generate_dataset

    body = load_body_model("anny:notoes_collapse10pc")
    ds = generate_dataset(n_sequences=1, n_frames=8, topology="notoes_collapse10pc",
                          garment="skirt")
    capture = dressed_capture(ds.sequences[0], body)
    print(f"# estimation of the 8-frame known-truth skirt, load {os.getloadavg()[0]:.2f}")
    print("| threads | run | seconds | init | arms | frame 0 | tracking | shape | smoothing "
          "| containment | vertex error, mm |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    seconds: dict[int, list[float]] = {1: [], 2: []}
    for run in range(REPEATS):
        for threads in (1, 2):
            est = estimate_body(capture.clothing, body, EstimationOptions(threads=threads))
            err = np.linalg.norm(est.vertices - capture.truth_vertices, axis=-1).mean() * 1000
            s = est.stage_seconds
            seconds[threads].append(est.seconds)
            stages = " | ".join(f"{s.get(k, 0.0):.1f}" for k in (
                "init", "arms", "frame 0", "tracking", "shape", "smoothing", "containment"))
            print(f"| {threads} | {run + 1} | {est.seconds:.1f} | {stages} | {err:.1f} |")
    last = {t: statistics.median(v[1:] or v) for t, v in seconds.items()}
    print(f"after warm-up: 1 thread {last[1]:.1f} s, 2 threads {last[2]:.1f} s "
          f"(ratio {last[2] / last[1]:.2f}); load after {os.getloadavg()[0]:.2f}")


def crane_profile(frames: int) -> None:
    """Print part 2."""
    import crane_report

    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation import estimate_body

    seq, _, _ = crane_report.read_crane(frames)
    body = load_body_model("anny:anny")
    load_body_model("anny:notoes_collapse10pc")
    prof = cProfile.Profile()
    prof.enable()
    est = estimate_body(seq, body)
    prof.disable()
    stats = pstats.Stats(prof)
    total = est.seconds

    def cumulative(file_part: str, name: str) -> float:
        return sum(v[3] for k, v in stats.stats.items()  # type: ignore[attr-defined]
                   if file_part in k[0] and k[2] == name)

    def builtin(name: str) -> float:
        return sum(v[3] for k, v in stats.stats.items()  # type: ignore[attr-defined]
                   if name in k[2])

    rows = {
        "correspondence refreshes (_Objective._nearest)": cumulative("objective.py", "_nearest"),
        "  of which winding numbers (SequenceWinding.inside)": cumulative("winding.py", "inside"),
        "autograd backward": builtin("run_backward"),
        "posing (_Objective.vertices)": cumulative("objective.py", "vertices"),
    }
    print(f"\n# cProfile of estimate_body on crane's first {frames} frames: {total:.1f} s, "
          f"load {os.getloadavg()[0]:.2f}")
    print("| part | seconds | share |")
    print("|---|---|---|")
    for label, sec in rows.items():
        print(f"| {label} | {sec:.1f} | {100 * sec / total:.0f} % |")
    print("stages:", {k: round(v, 1) for k, v in est.stage_seconds.items()})


def crane_run(frames: int) -> None:
    """One timed estimation of crane's first ``frames`` frames; prints one JSON line."""
    import json

    import crane_report

    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation import estimate_body

    seq, _, _ = crane_report.read_crane(frames)
    body = load_body_model("anny:anny")
    load_body_model("anny:notoes_collapse10pc")
    est = estimate_body(seq, body)
    print(json.dumps({"seconds": est.seconds, "stages": est.stage_seconds,
                      "outside": float(est.outside_fraction.mean())}))


def crane_against(frames: int, other: Path) -> None:
    """Print part 3: this checkout against ``other``, alternated in fresh processes."""
    import json
    import subprocess

    here = Path(__file__).resolve().parents[1]
    checkouts = {"this": here, "other": other.resolve()}
    seconds: dict[str, list[float]] = {k: [] for k in checkouts}
    print(f"\n# crane's first {frames} frames, this checkout ({here}) against {other}")
    print("| checkout | run | seconds | stages | outside % | load |")
    print("|---|---|---|---|---|---|")
    for run in range(REPEATS):
        for name, root in checkouts.items():
            env = {**os.environ, CODE_ENV: str(root)}
            load = os.getloadavg()[0]
            out = subprocess.run(
                [sys.executable, str(Path(__file__).resolve()), "--crane-run",
                 str(frames)], env=env, check=True, capture_output=True, text=True).stdout
            r = json.loads(out.strip().splitlines()[-1])
            seconds[name].append(r["seconds"])
            stages = ", ".join(f"{k} {v:.1f}" for k, v in r["stages"].items())
            print(f"| {name} | {run + 1} | {r['seconds']:.1f} | {stages} | "
                  f"{100 * r['outside']:.2f} | {load:.2f} |")
    ratio = statistics.median(seconds["this"]) / statistics.median(seconds["other"])
    print(f"this / other, medians: {ratio:.2f}")


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile-crane", type=int, default=0, metavar="N",
                    help="also profile the estimation on crane's first N frames")
    ap.add_argument("--no-threads", action="store_true", help="skip the threads table")
    ap.add_argument("--crane", type=int, default=0, metavar="N",
                    help="with --against: time crane's first N frames against another checkout")
    ap.add_argument("--against", type=Path, default=None, metavar="CHECKOUT")
    ap.add_argument("--crane-run", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.crane_run:
        crane_run(args.crane_run)
        return 0
    if args.crane and args.against is not None:
        crane_against(args.crane, args.against)
        return 0
    if not args.no_threads:
        threads_table()
    if args.profile_crane:
        crane_profile(args.profile_crane)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
