"""``clothlayer simulate``: simulated training data from the command line.

Every combination of the given materials and sizes is simulated on one body and motion (a
procedural walk or a BVH clip) and written as one dataset bundle, with a JSON report of
penetration, stretch and timing per sequence. newton (``clothlayer[sim]``) is imported only
when the command runs.

Example::

    clothlayer simulate out.zip --material silk --material denim --size 0.45x1.6 \\
        --size 0.55x2.0 --frames 60 --topology notoes_collapse10pc
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any

from clothlayer.errors import ClothlayerError, ValidationError


def add_simulate_command(subparsers: Any) -> None:
    """Register ``simulate`` on the ``clothlayer`` argparse CLI."""
    sim = subparsers.add_parser(
        "simulate", help="simulate a garment on a moving Anny body (needs clothlayer[sim])"
    )
    sim.add_argument("output", type=Path, help="dataset bundle to write (.zip or a new folder)")
    sim.add_argument("--garment", default="skirt", choices=["skirt"],
                     help="procedural garment (sized by --size)")
    sim.add_argument("--material", action="append", default=None,
                     help="a preset name or JSON such as '{\"preset\": \"silk\", "
                          "\"density\": 0.1}' (repeatable; default cotton)")
    sim.add_argument("--size", action="append", default=None, metavar="LENGTHxWIDTH",
                     help="skirt length (of waist-to-floor) and hem width (of hip girth) "
                          "ratios, e.g. 0.45x1.6 (repeatable)")
    sim.add_argument("--topology", default="anny", help="Anny topology of the body collider")
    sim.add_argument("--shape", action="append", default=[], metavar="NAME=VALUE",
                     help="Anny phenotype in [0, 1] (repeatable)")
    sim.add_argument("--frames", type=int, default=60)
    sim.add_argument("--fps", type=float, default=30.0)
    sim.add_argument("--speed", type=float, default=1.0, help="procedural walk speed, m/s")
    sim.add_argument("--bvh", type=Path, default=None, help="BVH clip instead of the walk")
    sim.add_argument("--bvh-units", default="cm", choices=["m", "cm", "mm"])
    sim.add_argument("--substeps", type=int, default=10)
    sim.add_argument("--iterations", type=int, default=5)
    sim.add_argument("--preroll", type=int, default=20, help="unrecorded settling frames")
    sim.add_argument("--rings", type=int, default=16, help="skirt resolution: rings")
    sim.add_argument("--around", type=int, default=48, help="skirt resolution: around")
    sim.add_argument("--report", type=Path, default=None, help="JSON report (default: stdout)")
    sim.set_defaults(func=simulate_command)


def _parse_size(text: str) -> tuple[float, float]:
    try:
        length, width = (float(x) for x in text.lower().split("x"))
    except ValueError:
        raise ValidationError("a size is LENGTHxWIDTH, e.g. 0.45x1.6", field="size",
                              value=text) from None
    return length, width


def _parse_material(text: str) -> Any:
    from clothlayer.simulation import material

    text = text.strip()
    if text.startswith("{"):
        try:
            spec = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValidationError(f"material JSON does not parse: {exc.msg}", field="material",
                                  value=text) from None
        return material(spec)
    return material(text)


def _parse_shape(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise ValidationError("a shape is NAME=VALUE", field="shape", value=item)
    return out


def simulate_command(args: argparse.Namespace) -> int:
    """Run ``clothlayer simulate``; returns the exit status (2 on bad input)."""
    try:
        return _run(args)
    except ClothlayerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from clothlayer.body import load_body_model
    from clothlayer.motion import WalkParameters, walk
    from clothlayer.simulation import (
        SimulationCase,
        simulate_dataset,
        sized_skirt,
        skirt_fit,
    )

    materials = [_parse_material(m) for m in (args.material or ["cotton"])]
    sizes = [_parse_size(s) for s in (args.size or ["0.45x1.6"])]
    shape = _parse_shape(args.shape)
    body = load_body_model(f"anny:{args.topology}")
    body.shape_vector(shape)  # refuses unknown names and values outside [0, 1]
    fps = args.fps
    if args.bvh is not None:
        from clothlayer.bvh import read_bvh

        motion = read_bvh(args.bvh, body=body, units=args.bvh_units)
        pose, translation, fps = motion.pose[: args.frames], motion.translation[: args.frames], \
            motion.fps
    else:
        pose, translation = walk(body.joint_names, args.frames, fps,
                                 WalkParameters(speed=args.speed))
    rest = body.rest_vertices(shape)
    garments = {s: sized_skirt(body, rest, length=s[0], width=s[1], n_rings=args.rings,
                               n_around=args.around) for s in sizes}
    cases = []
    for (mi, mat), size in itertools.product(enumerate(materials), sizes):
        g = garments[size]
        cases.append(SimulationCase(
            f"{args.garment}_m{mi}_l{size[0]:g}_w{size[1]:g}", g, mat,
            fit=skirt_fit(g, body, rest, args.around),
        ))
    groups = [name for name, n in (("material", len(materials)), ("fit", len(sizes))) if n > 1]

    def progress(name: str, fraction: float) -> None:
        print(f"[{fraction:5.0%}] {name}", file=sys.stderr, flush=True)

    sim = simulate_dataset(
        body, cases, shape=shape, pose=pose, translation=translation, fps=fps,
        substeps=args.substeps, iterations=args.iterations, preroll_frames=args.preroll,
        parameters=groups or ("material", "fit"), name=args.output.stem, bundle=args.output,
        progress=progress,
    )
    report = {"bundle": str(args.output), "sequences": sim.reports}
    text = json.dumps(report, indent=2)
    if args.report is not None:
        args.report.write_text(text + "\n")
    else:
        print(text)
    return 0
