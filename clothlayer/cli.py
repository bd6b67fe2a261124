"""The ``clothlayer`` command line: demo, train, synthesize, evaluate (and the service, and
``remote``: a server's API, clothlayer/cli_remote.py).

Every long step shows a progress bar (tqdm, on stderr); results go to files or, for
``evaluate``, JSON on stdout. Errors of the library are printed as one line naming the file,
frame, field and value, with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from clothlayer.errors import ClothlayerError, ValidationError


@contextmanager
def _stage_bar(title: str) -> Iterator[Any]:
    """A progress bar fed by ``progress(stage, fraction)`` callbacks."""
    from tqdm import tqdm

    bar = tqdm(total=1000, desc=title, unit="‰", file=sys.stderr, leave=True,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {postfix} [{elapsed}]")

    def progress(stage: str, fraction: float) -> None:
        bar.set_postfix_str(stage, refresh=False)
        bar.update(max(0, int(fraction * 1000) - bar.n))

    try:
        yield progress
    finally:
        bar.close()


def _parse_assignments(items: Sequence[str] | None, what: str) -> dict[str, Any]:
    """``["height=0.7", "material=0.1,0.2"]`` -> ``{"height": 0.7, "material": [0.1, 0.2]}``."""
    out: dict[str, Any] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValidationError(f"expected NAME=VALUE for {what}", field=what, value=item)
        try:
            numbers = [float(v) for v in value.split(",")]
        except ValueError as exc:
            raise ValidationError(f"{what} values must be numbers", field=f"{what}.{name}",
                                  value=value) from exc
        out[name] = numbers[0] if len(numbers) == 1 else numbers
    return out


def _motion_from_args(args: argparse.Namespace, joint_names: list[str], model_fps: float
                      ) -> tuple[np.ndarray, np.ndarray, float]:
    from clothlayer.motion import WalkParameters, read_bvh, resample_motion, walk

    if args.bvh:
        # mocap runs at 120 fps; the output plays at --fps, by default the model's rate
        motion = resample_motion(read_bvh(Path(args.bvh)), float(args.fps or model_fps))
        return motion.pose, motion.translation, motion.fps
    if args.motion:
        from clothlayer.formats import read_body

        body = read_body(args.motion)
        if body.pose is None or body.translation is None:
            raise ValidationError("the motion file has no pose", file=args.motion, field="pose")
        return body.pose, body.translation, float(args.fps or model_fps)
    walk_args = _parse_assignments(args.walk, "walk")
    try:
        params = WalkParameters(**walk_args)
    except TypeError as exc:
        raise ValidationError(f"unknown walk option; known: {list(WalkParameters().to_dict())}",
                              field="walk", value=sorted(walk_args)) from exc
    fps = float(args.fps or model_fps)
    pose, translation = walk(joint_names, args.frames, fps, params)
    return pose, translation, fps


# ------------------------------------------------------------------------------ commands


def cmd_demo(args: argparse.Namespace) -> int:
    """Generate a dataset, train, synthesize for a new shape and motion, write everything.

    With ``--bundle PATH.zip`` the generated dataset is also written as the zip the service's
    bundle endpoint takes (``dataset.json`` at its root); without ``--out`` that is all it
    does (no training), so a sample for the service costs only the generation.
    """
    from tqdm import tqdm

    from clothlayer.body import load_body_model
    from clothlayer.formats import write_bundle, write_sequence
    from clothlayer.metrics import mean_vertex_error_mm
    from clothlayer.motion import WalkParameters
    from clothlayer.synthesis import synthesize
    from clothlayer.synthetic import generate_sequence, make_garment, training_motions
    from clothlayer.training import TrainingConfig, train_model

    if args.out is None and args.bundle is None:
        raise ValidationError("give --out (a folder for everything) and/or --bundle (a .zip)",
                              field="out")
    bundle = Path(args.bundle) if args.bundle is not None else None
    if bundle is not None and bundle.suffix.lower() != ".zip":
        raise ValidationError("--bundle is the zip the service's bundle endpoint takes: its "
                              "name must end in .zip", file=str(bundle), field="bundle")
    started = time.perf_counter()
    steps = tqdm(total=5 if args.out is not None else 2, desc="demo", file=sys.stderr,
                 unit="step")
    steps.set_postfix_str("loading Anny (the first run builds its cache: minutes)")
    body = load_body_model(f"anny:{args.topology}")
    steps.update()
    steps.set_postfix_str("generating walks")
    binding = make_garment(body, args.garment)
    from clothlayer.sequence import Dataset

    motions = training_motions(args.sequences, seed=args.seed)
    dataset = Dataset(tuple(
        generate_sequence(body, binding, name=f"walk_{i:02d}", n_frames=args.frames,
                          motion=m).sequence
        for i, m in enumerate(tqdm(motions, desc="sequences", file=sys.stderr, leave=False))
    ), name=f"demo-{args.garment}")
    if bundle is not None:
        write_bundle(bundle, dataset)
    if args.out is None:
        steps.update()
        steps.close()
        assert bundle is not None
        print(f"bundle:  {bundle} ({args.sequences} sequences of {args.frames} frames, "
              f"{body.name}, {args.garment}; dataset.json at its root)")
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_bundle(out / "dataset", dataset)
    steps.update()
    steps.set_postfix_str("training")
    with _stage_bar("train") as progress:
        model = train_model(dataset, TrainingConfig(n_components=args.components,
                                                    seed=args.seed), progress=progress)
    model_dir = out / "model"
    if model_dir.exists():
        import shutil

        shutil.rmtree(model_dir)
    model.save(model_dir)
    steps.update()
    steps.set_postfix_str("synthesizing a new body shape and a new motion")
    shape_b = {"weight": 0.7, "height": 0.62, "gender": 0.3}
    new_motion = WalkParameters(speed=1.15, cadence=0.85, hip_amplitude=0.42,
                                knee_amplitude=0.6, arm_amplitude=0.3, twist=0.09,
                                turn_rate=0.15, phase=0.7)
    truth = generate_sequence(body, binding, name="new", n_frames=args.frames,
                              motion=new_motion, shape=shape_b).sequence
    assert truth.body.pose is not None and truth.body.translation is not None
    t0 = time.perf_counter()
    result = synthesize(model, pose=truth.body.pose, translation=truth.body.translation,
                        shape=shape_b, include_body=True)
    synth_seconds = time.perf_counter() - t0
    write_sequence(out / "synthesized_new_shape_new_motion.glb", result.clothing, result.body)
    write_sequence(out / "synthesized_new_shape_new_motion.npz", result.clothing, result.body)
    original = dataset.sequences[0]
    assert original.body.pose is not None and original.body.translation is not None
    recon = synthesize(model, pose=original.body.pose, translation=original.body.translation,
                       include_body=True)
    write_sequence(out / "training_sequence_reconstructed.glb", recon.clothing, recon.body)
    steps.update()
    steps.set_postfix_str("report")
    report = {
        "body_model": body.name,
        "garment": args.garment,
        "clothing_vertices": model.n_vertices,
        "sequences": args.sequences,
        "frames_per_sequence": args.frames,
        "metrics": model.manifest["metrics"],
        "new_shape": shape_b,
        "new_motion": new_motion.to_dict(),
        "new_shape_new_motion_error_mm": mean_vertex_error_mm(result.clothing.vertices,
                                                              truth.clothing.vertices),
        "synthesis_seconds": synth_seconds,
        "synthesis_warnings": result.warnings,
        "synthesis_quality": result.quality.to_dict() if result.quality is not None else None,
        "total_seconds": time.perf_counter() - started,
        "files": sorted(p.name for p in out.iterdir()),
    }
    (out / "report.json").write_text(json.dumps(report, indent=2))
    steps.update()
    steps.close()
    m = report["metrics"]
    print(f"model:   {model_dir}")
    if bundle is not None:
        print(f"bundle:  {bundle}")
    print(f"report:  {out / 'report.json'}")
    print(f"preview: {out / 'synthesized_new_shape_new_motion.glb'} (open in Blender or a "
          "glTF viewer)")
    print(f"E_train {m['E_train_mm']:.2f} mm, E_pred {m.get('E_pred_mm', float('nan')):.2f} mm, "
          f"new shape + new motion {report['new_shape_new_motion_error_mm']:.2f} mm, "
          f"total {report['total_seconds']:.0f} s")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Train a model from a dataset bundle."""
    from clothlayer.formats import read_bundle
    from clothlayer.training import TrainingConfig, train_model

    config_values: dict[str, Any] = {}
    if args.config:
        try:
            config_values = json.loads(Path(args.config).read_text())
        except json.JSONDecodeError as exc:
            raise ValidationError(f"training config is not JSON: {exc.msg}", file=args.config,
                                  field=f"line {exc.lineno} column {exc.colno}") from exc
    if args.components is not None:
        config_values["n_components"] = args.components
    config = TrainingConfig.from_dict(config_values)
    dataset = read_bundle(args.dataset)
    with _stage_bar("train") as progress:
        model = train_model(dataset, config, progress=progress)
    manifest = model.save(args.out)
    print(json.dumps({"model": str(args.out), "metrics": manifest["metrics"]}, indent=2))
    return 0


def cmd_synthesize(args: argparse.Namespace) -> int:
    """Synthesize a sequence from a model; the output format follows the extension."""
    from clothlayer.body import load_body_model
    from clothlayer.formats import write_sequence
    from clothlayer.model import ClothingModel
    from clothlayer.synthesis import synthesize

    model = ClothingModel.load(args.model)
    body = load_body_model(model.body_model)
    pose, translation, fps = _motion_from_args(args, body.joint_names, model.fps)
    with _stage_bar("synthesize") as progress:
        progress("synthesis", 0.1)
        result = synthesize(model, pose=pose, translation=translation,
                            shape=_parse_assignments(args.shape, "shape"),
                            parameters=_parse_assignments(args.param, "parameters"), fps=fps,
                            include_body=args.with_body, extrapolation=args.extrapolation,
                            resolve_collisions=not args.keep_collisions)
        progress("writing", 0.8)
        write_sequence(args.out, result.clothing, result.body)
        progress("done", 1.0)
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    quality = result.quality.to_dict() if result.quality is not None else None
    if quality is not None:
        print(_quality_lines(quality), file=sys.stderr)
    print(json.dumps({"out": str(args.out), "frames": result.clothing.n_frames,
                      "warnings": result.warnings, "quality": quality}))
    return 0


def _quality_lines(quality: dict[str, Any]) -> str:
    """The quality report, for a person reading the terminal."""
    def against(value: float, trained: float | None, unit: str) -> str:
        if trained is None:
            return f"{value:.2f} {unit} (no training figure)"
        return f"{value:.2f} {unit} (training {trained:.2f})"

    lines = [
        f"quality: {quality['verdict']}",
        f"  penetration: max {quality['penetration_max_mm']:.1f} mm, "
        f"{100 * quality['penetration_share']:.2f} % of vertices deeper than 2 mm",
        f"  edge stretch: {quality['stretch_min']:.2f} / {quality['stretch_mean']:.2f} / "
        f"{quality['stretch_max']:.2f} (min / mean / max)",
        f"  jitter: {against(quality['jitter_mm'], quality['training_jitter_mm'], 'mm')}",
        "  fastest vertex: "
        + against(quality["max_vertex_speed"], quality["training_max_vertex_speed"], "m/s"),
        f"  inputs out of range: {100 * quality['frames_out_of_range']:.0f} % of frames",
    ]
    lines += [f"  - {reason}" for reason in quality["reasons"]]
    return "\n".join(lines)


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Synthesize every sequence of a dataset and print the errors as JSON."""
    from tqdm import tqdm

    from clothlayer.formats import read_bundle
    from clothlayer.metrics import vertex_errors_mm
    from clothlayer.model import ClothingModel
    from clothlayer.synthesis import synthesize

    model = ClothingModel.load(args.model)
    dataset = read_bundle(args.dataset)
    rows = []
    all_errors = []
    for seq in tqdm(dataset.sequences, desc="evaluate", file=sys.stderr):
        if seq.body.pose is None or seq.body.translation is None:
            raise ValidationError("evaluation needs the body pose", file=seq.name,
                                  field="body.pose")
        result = synthesize(model, pose=seq.body.pose, translation=seq.body.translation,
                            shape=seq.body.shape, parameters=seq.parameters,
                            fps=seq.clothing.fps)
        if result.clothing.n_vertices != seq.clothing.n_vertices:
            raise ValidationError("the dataset's garment is not the model's", file=seq.name,
                                  field="clothing.vertices", value=seq.clothing.n_vertices)
        err = vertex_errors_mm(result.clothing.vertices, seq.clothing.vertices)
        all_errors.append(err.ravel())
        rows.append({"name": seq.name, "frames": seq.clothing.n_frames,
                     "mean_mm": float(err.mean()), "max_mm": float(err.max()),
                     "per_frame_mm": err.mean(axis=1).round(3).tolist(),
                     "warnings": result.warnings})
    flat = np.concatenate(all_errors)
    print(json.dumps({"model": str(args.model), "dataset": dataset.name,
                      "mean_mm": float(flat.mean()), "p95_mm": float(np.percentile(flat, 95)),
                      "training_metrics": model.manifest.get("metrics", {}),
                      "sequences": rows}, indent=2))
    return 0


# --------------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (every command has ``--help``)."""
    parser = argparse.ArgumentParser(
        prog="clothlayer",
        description="Learn the clothing layer of dressed-human mesh sequences and synthesize "
                    "new ones (offset layer over Anny, PCA, MLP regression).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="generate data, train, synthesize, write a report "
                          "(--bundle alone: only a sample dataset bundle zip)")
    demo.add_argument("--out", default=None,
                      help="output folder: the dataset bundle, a trained model, a report, .glb "
                      "previews")
    demo.add_argument("--bundle", default=None, metavar="PATH.zip",
                      help="also write the dataset as a bundle zip (dataset.json at its root: "
                      "what the service's bundle endpoint takes); alone, without --out, only "
                      "this (no training)")
    demo.add_argument("--topology", default="anny", help="Anny topology (default: anny)")
    demo.add_argument("--garment", default="skirt", choices=["skirt", "shirt"])
    demo.add_argument("--sequences", type=int, default=8)
    demo.add_argument("--frames", type=int, default=60)
    demo.add_argument("--components", type=int, default=40)
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=cmd_demo)

    train = sub.add_parser("train", help="train a model from a dataset bundle")
    train.add_argument("dataset", help="dataset bundle (folder or zip with dataset.json)")
    train.add_argument("--out", required=True, help="new model folder")
    train.add_argument("--components", type=int, default=None, help="PCA components")
    train.add_argument("--config", help="JSON file of training options")
    train.set_defaults(func=cmd_train)

    synth = sub.add_parser("synthesize", help="synthesize a sequence from a model")
    synth.add_argument("model", help="model folder")
    synth.add_argument("--out", required=True,
                       help="output file: .glb, .npz, .zip (OBJ per frame), .pc2 or "
                       ".usdc/.usd (USD mesh cache, metres, Y-up)")
    synth.add_argument("--motion", help="body .npz with pose and translation")
    synth.add_argument("--bvh", help="a BVH clip (CMU skeleton), retargeted onto Anny")
    synth.add_argument("--walk", nargs="*", metavar="NAME=VALUE",
                       help="procedural walk options (speed=1.2 cadence=0.9 ...)")
    synth.add_argument("--frames", type=int, default=60, help="frames of a procedural walk")
    synth.add_argument("--fps", type=float, default=None,
                       help="output frame rate (default: the model's); a BVH clip is "
                       "resampled to it, a --motion file is taken to be at it")
    synth.add_argument("--shape", nargs="*", metavar="NAME=VALUE",
                       help="Anny phenotypes, e.g. height=0.7 weight=0.4")
    synth.add_argument("--param", nargs="*", metavar="NAME=VALUE",
                       help="semantic parameters, e.g. fit=1.1 material=0.1,0.3")
    synth.add_argument("--with-body", action="store_true", help="also write the body")
    synth.add_argument("--extrapolation", choices=["bounded", "free"], default="bounded",
                       help="bounded (default): inputs and PCA coefficients saturate softly at "
                       "their training ranges; free: the bare regression")
    synth.add_argument("--keep-collisions", action="store_true",
                       help="leave garment vertices inside the body where the model put them")
    synth.set_defaults(func=cmd_synthesize)

    evaluate = sub.add_parser("evaluate", help="JSON errors of a model on a dataset")
    evaluate.add_argument("model")
    evaluate.add_argument("dataset")
    evaluate.set_defaults(func=cmd_evaluate)

    from clothlayer.cli_simulate import add_simulate_command

    add_simulate_command(sub)
    from clothlayer.cli_remote import add_remote_commands

    add_remote_commands(sub)
    try:
        from clothlayer.cli_serve import add_service_commands
    except ImportError:  # the service is optional for the library
        pass
    else:
        add_service_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``clothlayer`` command."""
    from clothlayer.body.anny_model import configure_caches

    configure_caches()
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ClothlayerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
