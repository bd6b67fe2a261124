"""``clothlayer simulate``: simulated training data from the command line.

Every combination of the given materials and sizes is simulated on one body and motion (a
procedural walk or a BVH clip) and written as one dataset bundle, with a JSON report of
penetration, stretch and timing per sequence. newton (``clothlayer[sim]``) is imported only
when the command runs.

Garments (``--garment``): the procedural ``skirt``, ``dress``, ``tshirt`` and ``trousers``,
sized by ``--size`` (ratios to body measurements, see ``clothlayer.garment_sizes``), or a
MakeHuman garment, ``makehuman:<.mhclo path, its folder, or a name under
../shared/data/garments/makehuman>``, bound to Anny's ``anny-full`` topology, lifted clear of
the collider's skin and pinned at the top of each of its pieces (a suit's collar and
waistband).

Example::

    clothlayer simulate out.zip --material silk --material denim --size 0.45x1.6 \\
        --size 0.55x2.0 --frames 60 --topology notoes_collapse10pc
    clothlayer simulate tee.zip --garment tshirt --size 0.85x0.3x1.2 --size 1.0x0.45x1.4
    clothlayer simulate suit.zip --garment makehuman:female_casualsuit01 --substeps 10
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
from pathlib import Path
from typing import Any

from clothlayer.errors import ClothlayerError, ValidationError

#: ``--size`` per garment: the ratios, ``x``-separated, in this order.
SIZE_HELP = {
    "skirt": "LENGTHxWIDTH: length / waist-to-floor, hem circumference / hip girth "
             "(default 0.45x1.6)",
    "dress": "LENGTHxWIDTH: top band (chest) to hem / top band to floor, hem circumference "
             "/ hip girth (default 0.55x1.8)",
    "tshirt": "LENGTHxSLEEVExGIRTH: neck base to hem / neck base to crotch, sleeve / arm "
              "(shoulder seam to wrist), girth above the hem / body girth there "
              "(default 0.85x0.3x1.2)",
    "trousers": "LENGTHxWIDTH: waistband to hem / waist-to-floor, leg girth above the hem / "
                "body leg girth there (default 0.8x1.4)",
}
#: Where ``makehuman:<name>`` garments are looked up (besides a path).
MAKEHUMAN_DIR = Path("data/garments/makehuman")


def add_simulate_command(subparsers: Any) -> None:
    """Register ``simulate`` on the ``clothlayer`` argparse CLI."""
    sim = subparsers.add_parser(
        "simulate", help="simulate a garment on a moving Anny body (needs clothlayer[sim])"
    )
    sim.add_argument("output", type=Path, help="dataset bundle to write (.zip or a new folder)")
    sim.add_argument("--garment", default="skirt", metavar="GARMENT",
                     help="skirt, dress, tshirt, trousers (procedural, sized by --size) or "
                          "makehuman:<.mhclo path or name under "
                          "../shared/data/garments/makehuman> (default skirt)")
    sim.add_argument("--material", action="append", default=None,
                     help="a preset name or JSON such as '{\"preset\": \"silk\", "
                          "\"density\": 0.1}' (repeatable; default cotton)")
    sim.add_argument("--size", action="append", default=None, metavar="SIZE",
                     help="garment size as ratios to the body, repeatable; "
                          + "; ".join(f"{k}: {v}" for k, v in SIZE_HELP.items())
                          + "; MakeHuman garments take none")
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
    sim.add_argument("--rings", type=int, default=16, help="skirt/dress resolution: rings")
    sim.add_argument("--around", type=int, default=48, help="skirt/dress resolution: around")
    sim.add_argument("--subdivisions", type=int, default=0,
                     help="tshirt/trousers resolution: subdivisions of the body's triangles")
    sim.add_argument("--report", type=Path, default=None, help="JSON report (default: stdout)")
    sim.set_defaults(func=simulate_command)


def _parse_size(text: str, garment: str = "skirt") -> tuple[float, ...]:
    """``0.45x1.6`` -> ``(0.45, 1.6)``: as many ratios as the garment has (``SIZE_HELP``)."""
    from clothlayer.garment_sizes import SIZE_KEYS

    n = len(SIZE_KEYS[garment])
    try:
        values = tuple(float(x) for x in text.lower().split("x"))
    except ValueError:
        values = ()
    if len(values) != n:
        raise ValidationError(f"a {garment} size is {SIZE_HELP[garment].split(':')[0]}",
                              field="size", value=text)
    return values


def _makehuman_path(spec: str) -> Path:
    """The ``.mhclo`` of ``makehuman:<spec>``: a file, a folder holding ``<folder>.mhclo``,
    or a name under ``$CLOTHLAYER_SHARED_DIR`` or ``../shared`` (of the working directory or
    the repository)."""
    roots = [Path(os.environ["CLOTHLAYER_SHARED_DIR"])] if "CLOTHLAYER_SHARED_DIR" in \
        os.environ else []
    roots += [Path.cwd().parent / "shared", Path(__file__).resolve().parents[2] / "shared"]
    candidates = [Path(spec), Path(spec) / f"{Path(spec).name}.mhclo"]
    candidates += [r / MAKEHUMAN_DIR / spec / f"{spec}.mhclo" for r in roots]
    for path in candidates:
        if path.is_file():
            return path
    raise ValidationError("no such MakeHuman garment (a .mhclo path, its folder, or a name "
                          f"under ../shared/{MAKEHUMAN_DIR})", field="garment",
                          value=f"makehuman:{spec}")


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
    from clothlayer.garment_sizes import SIZE_KEYS, garment_fit, sized_garment
    from clothlayer.motion import WalkParameters, walk
    from clothlayer.simulation import PinMode, SimulationCase, simulate_dataset

    garment = args.garment
    makehuman = garment.startswith("makehuman:")
    if not makehuman and garment not in SIZE_KEYS:
        raise ValidationError(f"unknown garment; expected one of {sorted(SIZE_KEYS)} or "
                              "makehuman:<name>", field="garment", value=garment)
    if makehuman and args.size:
        raise ValidationError("a MakeHuman garment comes in its own size", field="size",
                              value=args.size[0])
    mhclo = _makehuman_path(garment.removeprefix("makehuman:")) if makehuman else None
    materials = [_parse_material(m) for m in (args.material or ["cotton"])]
    sizes = [] if makehuman else [_parse_size(s, garment) for s in (args.size or [])]
    shape = _parse_shape(args.shape)
    body = load_body_model(f"anny:{args.topology}")
    body.shape_vector(shape)  # refuses unknown names and values outside [0, 1]
    fps = args.fps
    if args.bvh is not None:
        from clothlayer.bvh import read_bvh, resample_motion

        # mocap is 120 fps: simulate and record at --fps (30 by default), the rate models train at
        motion = resample_motion(read_bvh(args.bvh, body=body, units=args.bvh_units), fps)
        pose, translation = motion.pose[: args.frames], motion.translation[: args.frames]
    else:
        pose, translation = walk(body.joint_names, args.frames, fps,
                                 WalkParameters(speed=args.speed))
    rest = body.rest_vertices(shape)
    cases = []
    garment_body = None
    pin: PinMode = "waistband"
    if mhclo is not None:
        from clothlayer.garments import clear_of_body, load_mhclo

        path = mhclo
        garment_body, pin = load_body_model("anny:anny-full"), "tops"
        binding = clear_of_body(load_mhclo(path), garment_body.rest_vertices(shape), rest,
                                body.faces)
        cases = [SimulationCase(f"{path.stem}_m{mi}", binding, mat)
                 for mi, mat in enumerate(materials)]
    else:
        from clothlayer.garment_sizes import DEFAULT_SIZES

        keys = SIZE_KEYS[garment]
        sizes = sizes or [tuple(DEFAULT_SIZES[garment][k] for k in keys)]
        built = {}
        for size in sizes:
            g = sized_garment(garment, body, rest, dict(zip(keys, size, strict=True)),
                              n_rings=args.rings, n_around=args.around,
                              subdivisions=args.subdivisions)
            built[size] = (g, garment_fit(garment, g, body, rest, args.around))
        for (mi, mat), size in itertools.product(enumerate(materials), sizes):
            g, fit = built[size]
            label = "_".join(f"{k[0]}{v:g}" for k, v in zip(keys, size, strict=True))
            cases.append(SimulationCase(f"{garment}_m{mi}_{label}", g, mat, fit=fit))
    groups = [name for name, n in (("material", len(materials)), ("fit", len(sizes))) if n > 1]

    def progress(name: str, fraction: float) -> None:
        print(f"[{fraction:5.0%}] {name}", file=sys.stderr, flush=True)

    sim = simulate_dataset(
        body, cases, shape=shape, pose=pose, translation=translation, fps=fps,
        substeps=args.substeps, iterations=args.iterations, preroll_frames=args.preroll,
        pin=pin, garment_body=garment_body, parameters=groups or ("material", "fit"),
        name=args.output.stem, bundle=args.output, progress=progress,
    )
    report = {"bundle": str(args.output), "sequences": sim.reports}
    text = json.dumps(report, indent=2)
    if args.report is not None:
        args.report.write_text(text + "\n")
    else:
        print(text)
    return 0
