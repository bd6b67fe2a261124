"""``clothlayer simulate``: simulated training data from the command line.

Every combination of the given motions, materials and sizes is simulated on one body and
written as one dataset bundle, with a JSON report of penetration, stretch and timing per
sequence. newton (``clothlayer[sim]``) is imported only when the command runs.

Motions: any number of BVH clips (``--bvh``, repeatable, each whole or a window of it,
``clip.bvh:120-360`` in the file's own frames or ``clip.bvh:2s-6s`` in seconds; a rest
pose its converter prepended at frame 0 is dropped first, and frames are counted from the
file's frame 0 all the same), each also mirrored left-right with ``--mirror``, and any number of
procedural walks (``--walk SPEED``); with neither, one walk at ``--speed``. Every motion is
resampled to ``--fps`` and cut to ``--frames``.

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
    clothlayer simulate lib.zip --bvh 002_01.bvh --bvh 005_02.bvh:2s-6s --walk 1.2 --mirror
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import re
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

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
        "simulate", help="simulate a garment on a moving Anny body (needs clothlayer[sim])",
        description="Simulate every combination of motions, materials and sizes on one Anny "
                    "body and write them as one new dataset bundle, OUT. Motions: each --bvh "
                    "clip (whole or a window, counted in the file's own frames from its "
                    "frame 0, a prepended T-pose included though it is dropped), each also "
                    "mirrored with --mirror, and each --walk; with neither --bvh nor --walk, "
                    "one walk at --speed. Every motion is resampled to --fps and cut to "
                    "--frames.",
    )
    sim.add_argument("output", type=Path, metavar="OUT",
                     help="dataset bundle to write (.zip or a new folder): the output, "
                          "never an input")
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
    sim.add_argument("--frames", type=int, default=60,
                     help="frames of each motion: a walk's length, a clip's cap; 0 keeps every "
                          "clip or window whole (only with --bvh and no --walk); default 60")
    sim.add_argument("--fps", type=float, default=30.0,
                     help="frame rate every motion is resampled to (default 30)")
    sim.add_argument("--speed", type=float, default=1.0,
                     help="speed of the one procedural walk simulated when no --bvh and no "
                          "--walk is given, m/s (default 1.0)")
    sim.add_argument("--walk", type=float, action="append", default=[], metavar="SPEED",
                     help="a procedural walk at SPEED m/s (repeatable)")
    sim.add_argument("--bvh", action="append", default=[], metavar="CLIP[:WINDOW]",
                     help="a BVH clip (repeatable): CMU, MotionBuilder, Mixamo or Character "
                          "Creator joint names, units and up axis detected; WINDOW is "
                          "START-END in the file's frames (120-360: frames 120 to 359) or in "
                          "seconds (2s-6s, 2.5s-4s), END excluded, either side may be empty")
    sim.add_argument("--mirror", action="store_true",
                     help="also simulate every --bvh clip mirrored left-right (augmentation; "
                          "walks are left-right symmetric and are not mirrored)")
    sim.add_argument("--bvh-units", default="auto", choices=["auto", "m", "cm", "mm"],
                     help="units of the BVH files (default auto: told from the leg length)")
    sim.add_argument("--substeps", type=int, default=10)
    sim.add_argument("--iterations", type=int, default=5)
    sim.add_argument("--preroll", type=int, default=20, help="unrecorded settling frames")
    sim.add_argument("--pin-stiffness", default=None, metavar="N/M",
                     help="stiffness of the springs that hold the garment's band to where the "
                          "body carries it, N/m (default 50), or 'kinematic' for zero-mass "
                          "pins the body's contact cannot move")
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


def _parse_window(spec: str) -> tuple[Path, str, str]:
    """``clip.bvh:120-360`` -> (path, "120", "360"); ``clip.bvh`` -> (path, "", "")."""
    path, sep, window = spec.rpartition(":")
    if not sep or not re.fullmatch(r"[0-9.]*s?-[0-9.]*s?", window) or Path(spec).is_file():
        return Path(spec), "", ""
    start, _, end = window.partition("-")
    return Path(path), start, end


def _window_frame(value: str, fps: float, spec: str, what: str) -> int | None:
    """A window bound in source frames: ``"120"`` is frame 120, ``"2.5s"`` the frame at 2.5 s."""
    if not value:
        return None
    try:
        if value.endswith("s"):
            return int(round(float(value[:-1]) * fps))
        return int(value)
    except ValueError:
        raise ValidationError(f"a window {what} is a frame (120) or seconds (2.5s)",
                              field="bvh", value=spec) from None


def _pin_stiffness(value: str | None) -> float | None:
    """``--pin-stiffness``: N/m, the default's when omitted, ``None`` for ``kinematic``."""
    from clothlayer.simulation import DEFAULT_PIN_STIFFNESS

    if value is None:
        return DEFAULT_PIN_STIFFNESS
    if value == "kinematic":
        return None
    try:
        stiffness = float(value)
    except ValueError:
        stiffness = math.nan
    if not (math.isfinite(stiffness) and stiffness > 0):
        raise ValidationError("--pin-stiffness must be a positive number (N/m) or 'kinematic'",
                              field="pin_stiffness", value=value)
    return stiffness


def _clip_motions(spec: str, body: Any, fps: float, n_frames: int, units: str,
                  mirrored: bool, keep_arms_clear: bool = True
                  ) -> list[tuple[str, Any, Any, dict[str, Any]]]:
    """The motions of one ``--bvh`` argument: (name, pose, translation, description);
    ``keep_arms_clear=False`` gives the raw retarget (see :func:`clothlayer.bvh.retarget`)."""
    from clothlayer.bvh import read_bvh, resample_motion
    from clothlayer.motion import mirror

    path, start, end = _parse_window(spec)
    if not path.is_file():
        raise ValidationError("no such BVH file", field="bvh", value=str(path))
    raw = read_bvh(path, body=body, units=units, keep_arms_clear=keep_arms_clear)
    src_fps = raw.fps
    a = _window_frame(start, src_fps, spec, "start")
    b = _window_frame(end, src_fps, spec, "end")
    total = raw.n_frames + raw.dropped_frames  # frames of the file, counted from its frame 0
    a = 0 if a is None else a
    b = total if b is None else b
    if not 0 <= a < b <= total or b - raw.dropped_frames < 2:
        raise ValidationError(f"window {a}-{b} is not inside the clip's frames 0-{total} "
                              f"({total / src_fps:.2f} s at {src_fps:g} fps)", field="bvh",
                              value=spec)
    lo = max(a - raw.dropped_frames, 0)
    hi = b - raw.dropped_frames
    window = replace(raw, pose=raw.pose[lo:hi], translation=raw.translation[lo:hi])
    window = replace(window, translation=window.translation - np.append(
        window.translation[0, :2], 0.0))  # each window starts at the horizontal origin
    motion = resample_motion(window, fps)
    cap = n_frames or motion.n_frames
    pose, translation = motion.pose[:cap], motion.translation[:cap]
    name = path.stem + (f"_f{a}-{b}" if start or end else "")
    info = {"source": str(path), "window_frames": [a, b], "source_fps": round(src_fps, 4),
            "dropped_rest_frame": bool(raw.dropped_frames), "units": raw.source_units,
            "up_axis": raw.source_up_axis, "frames": int(len(pose)), "mirrored": False}
    out = [(name, pose, translation, info)]
    if mirrored:
        m_pose, m_translation = mirror(body.joint_names, pose, translation)
        out.append((f"{name}_mirror", m_pose, m_translation, {**info, "mirrored": True}))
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
    pin_stiffness = _pin_stiffness(args.pin_stiffness)
    body = load_body_model(f"anny:{args.topology}")
    body.shape_vector(shape)  # refuses unknown names and values outside [0, 1]
    fps = args.fps
    if args.frames < 2 and not (args.frames == 0 and args.bvh and not args.walk):
        raise ValidationError("a motion needs at least 2 frames (0, whole clips, only with "
                              "--bvh and no --walk)", field="frames", value=args.frames)
    # mocap is 60-120 fps: simulated and recorded at --fps (30 by default), the models' rate
    motions: list[tuple[str, Any, Any, dict[str, Any]]] = []
    for spec in args.bvh:
        motions += _clip_motions(spec, body, fps, args.frames, args.bvh_units, args.mirror)
    speeds = args.walk or ([] if args.bvh else [args.speed])
    for speed in speeds:
        pose, translation = walk(body.joint_names, args.frames, fps, WalkParameters(speed=speed))
        motions.append((f"walk{speed:g}", pose, translation,
                        {"walk_speed": speed, "frames": args.frames}))
    names = [m[0] for m in motions]
    if len(set(names)) != len(names):
        raise ValidationError("the same motion is given twice", field="bvh",
                              value=next(n for n in names if names.count(n) > 1))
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
    # one case per motion: named after it when there are several (one motion keeps the names)
    cases = [replace(c, name=c.name if len(motions) == 1 else f"{c.name}__{m_name}",
                     pose=m_pose, translation=m_translation)
             for m_name, m_pose, m_translation, _ in motions for c in cases]

    def progress(name: str, fraction: float) -> None:
        print(f"[{fraction:5.0%}] {name}", file=sys.stderr, flush=True)

    sim = simulate_dataset(
        body, cases, shape=shape, fps=fps,
        substeps=args.substeps, iterations=args.iterations, preroll_frames=args.preroll,
        pin=pin, pin_stiffness=pin_stiffness, garment_body=garment_body,
        parameters=groups or ("material", "fit"),
        name=args.output.stem, bundle=args.output, progress=progress,
    )
    report = {"bundle": str(args.output), "motions": {m[0]: m[3] for m in motions},
              "sequences": sim.reports}
    text = json.dumps(report, indent=2)
    if args.report is not None:
        args.report.write_text(text + "\n")
    else:
        print(text)
    return 0
