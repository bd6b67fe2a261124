"""One command for the paper's simulated applications (§5): writes ``docs/results/simulated.md``.

Every figure is measured against the simulation of the same case, beside baselines:

- Body shape (§5.1): the skirt on 3 Anny shapes under one walk, one model (motion only: the
  shape enters through the offset layer on the body), synthesized on a 4th, new shape.
- Dynamics (§5.1): the skirt under 5 walks (speed, cadence and amplitudes together), train on
  4, predict the held-out middle one.
- Material (§5.2): the 8 material presets, material vectors (log10 of every solver parameter)
  reduced to 4 by PCA; train on 7 with Gaussian noise on the material inputs, predict the 8th;
  every preset held out in turn. New materials sampled in the reduced space.
- Fit (§5.3): 5 sizes (length and hem width as ratios to body measurements), train on 4,
  predict a held-out one.
- Material and fit in one model: a 3 materials x 2 lengths x 2 widths grid, one cell held out;
  each group changed on its own in synthesis, the change of measured descriptors (length, hem
  width, swing) beside the simulated change (cross-talk).

Simulations are cached (``bench/_simulated.py``); a second run reuses them. Renders coloured by
per-vertex error (blue 0 mm -> red >= 50 mm) go to ``docs/results/simulated/``.

Small on purpose (1,229-vertex Anny, a 384-vertex skirt, 36 frames). Run:
``.venv/bin/python bench/simulated_report.py`` (``--quick`` for a short development run that
writes under ``/tmp``; ``--sections shape,grid`` for a subset).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, SHARED
from _render import DrawMesh, error_mesh, grey_mesh, rasterise, save_panel
from _simulated import (
    Simulated,
    cache_root,
    carried,
    descriptors,
    quasi_static,
    simulate_cached,
    skinned,
)

from clothlayer.body import load_body_model
from clothlayer.body.anny_model import AnnyBody
from clothlayer.body.skinning import skin
from clothlayer.garments import GarmentBinding
from clothlayer.metrics import mean_vertex_error_mm, vertex_errors_mm
from clothlayer.model import ClothingModel
from clothlayer.motion import WalkParameters, read_bvh, walk
from clothlayer.sequence import Dataset
from clothlayer.sequence import Sequence as ClothSequence
from clothlayer.simulation import (
    MATERIAL_PRESETS,
    PinMode,
    SimulationCase,
    sized_skirt,
    skirt_fit,
)
from clothlayer.synthesis import SynthesisResult, synthesize
from clothlayer.training import TrainingConfig, train_model
from clothlayer.typed import FloatArray

TOPOLOGY = "notoes_collapse10pc"
RINGS, AROUND, FPS = 12, 32, 30.0
NOISE = {"parameter_noise": 0.5, "noise_copies": 8}
#: The skirt of the shape, dynamics and material sections (ratios to body measurements).
BASE_SIZE = (0.45, 1.6)
#: Body shapes of §5.1: three training shapes and a new one inside their range.
TRAIN_SHAPES: dict[str, dict[str, float]] = {
    "shape_a": {"gender": 0.2, "weight": 0.35, "height": 0.35},
    "shape_b": {"gender": 0.8, "weight": 0.6, "height": 0.65},
    "shape_c": {"gender": 0.5, "weight": 0.85, "height": 0.45},
}
NEW_SHAPE = {"gender": 0.55, "weight": 0.6, "height": 0.5}
#: Walk speeds (m/s) of the dynamics section; the held-out one lies between training ones.
TRAIN_SPEEDS = (0.5, 0.8, 1.4, 1.7)
HELD_SPEED = 1.1
#: A motion-capture clip held out in the dynamics section: BVH file and start (seconds); its
#: 4.5 s-5.7 s stretch is a walk at about 1.1 m/s with little vertical motion.
CMU_CLIP = (SHARED / "data/motion/cmu/scaled_131_01.bvh", 4.5)
#: The material x fit grid: materials, skirt lengths, hem widths (ratios); the held-out cell.
GRID_MATERIALS = ("silk", "cotton", "denim")
GRID_LENGTHS = (0.38, 0.50)
GRID_WIDTHS = (1.5, 2.0)
GRID_HELD = "cotton_L1W1"
#: Tan, the colour of the simulated (true) garment in the renders.
TRUTH_COLOUR = (0.85, 0.72, 0.52)


def log(line: str) -> None:
    """Print a timestamped progress line."""
    print(f"[{time.strftime('%H:%M:%S')}] {line}", flush=True)


def gait(speed: float) -> WalkParameters:
    """A walk whose cadence and swing grow with speed (the default walk at 1 m/s)."""
    return WalkParameters(speed=speed, cadence=0.6 + 0.25 * speed,
                          hip_amplitude=0.25 + 0.2 * speed, knee_amplitude=0.4 + 0.3 * speed,
                          arm_amplitude=0.15 + 0.2 * speed)


@dataclass(frozen=True)
class Drive:
    """The motion a section simulates under: pose ``(T, J, 3)``, translation ``(T, 3)``, its
    description (part of the simulation cache's key) and its name in the report's text."""

    pose: FloatArray
    translation: FloatArray
    describe: dict[str, Any]
    text: str


@dataclass
class Setup:
    """What every section shares: body, motion, solver and training settings, outputs."""

    body: AnnyBody
    rest: FloatArray
    frames: int
    sim: dict[str, int]
    max_iterations: int
    out_md: Path
    render_dir: Path
    simulated: list[Simulated] = field(default_factory=list)
    timings: list[tuple[str, float, float]] = field(default_factory=list)
    #: Every synthesis of the run, by label (with its quality report).
    results: list[tuple[str, SynthesisResult]] = field(default_factory=list)
    #: A section's measured rows for a caller that states targets on them: ``"shape"``
    #: (label, mm) with the model first, ``"material"`` (held out, model mm, nearest mm,
    #: E_train mm).
    findings: dict[str, list[tuple[Any, ...]]] = field(default_factory=dict)

    def motion(self, params: WalkParameters) -> tuple[FloatArray, FloatArray]:
        return walk(self.body.joint_names, self.frames, FPS, params)

    def walk_drive(self, params: WalkParameters, text: str) -> Drive:
        """A procedural walk as a section's :class:`Drive`."""
        pose, translation = self.motion(params)
        return Drive(pose, translation, {"walk": params.to_dict()}, text)

    def skirt(self, length: float, width: float, rest: FloatArray | None = None
              ) -> GarmentBinding:
        return sized_skirt(self.body, self.rest if rest is None else rest, length=length,
                           width=width, n_rings=RINGS, n_around=AROUND)

    def simulate(self, label: str, cases: Sequence[SimulationCase], *,
                 shape: Mapping[str, float] | None = None, pose: FloatArray,
                 translation: FloatArray, parameters: Sequence[str],
                 describe: Mapping[str, Any], pin: PinMode = "waistband",
                 garment_body: AnnyBody | None = None) -> Simulated:
        out = simulate_cached(label, self.body, cases, shape=shape, pose=pose,
                              translation=translation, fps=FPS, sim=self.sim,
                              parameters=parameters, describe=describe, log=log, pin=pin,
                              garment_body=garment_body)
        self.simulated.append(out)
        return out

    def write(self, lines: Sequence[str], seconds: float) -> None:
        """Write the report's markdown lines to :attr:`out_md`."""
        self.out_md.parent.mkdir(parents=True, exist_ok=True)
        self.out_md.write_text("\n".join(lines) + "\n")
        reused = sum(p.reused for p in self.simulated)
        log(f"wrote {self.out_md} in {seconds:.0f} s ({reused} of {len(self.simulated)} "
            "datasets reused)")

    def config(self, **extra: Any) -> TrainingConfig:
        return TrainingConfig(n_components=40, test_fraction=0.0,
                              max_iterations=self.max_iterations, **extra)

    def train(self, label: str, dataset: Dataset, config: TrainingConfig) -> ClothingModel:
        t0 = time.perf_counter()
        model = train_model(dataset, config)
        log(f"{label}: trained on {len(dataset.sequences)} sequences in "
            f"{time.perf_counter() - t0:.0f} s (E_train "
            f"{model.manifest['metrics']['E_train_mm']:.2f} mm)")
        return model

    def synth(self, label: str, model: ClothingModel, pose: FloatArray,
              translation: FloatArray, shape: Mapping[str, float] | None = None,
              parameters: Mapping[str, Any] | None = None) -> FloatArray:
        """Synthesize and record the time per frame."""
        t0 = time.perf_counter()
        out = synthesize(model, pose=pose, translation=translation, fps=FPS, shape=shape,
                         parameters=parameters)
        ms = 1000 * (time.perf_counter() - t0) / len(pose)
        for w in out.warnings:
            log(f"{label}: range warning: {w}")
        self.timings.append((label, ms, float(len(out.warnings))))
        self.results.append((label, out))
        return np.asarray(out.clothing.vertices)

    def posed_body(self, shape: Mapping[str, float], pose: FloatArray,
                   translation: FloatArray) -> FloatArray:
        transforms = self.body.joint_transforms(shape, pose, translation)
        return skin(self.body.skinning_weights, transforms, self.body.rest_vertices(shape))

    def render(self, name: str, title: str, truth: FloatArray, faces: Any, body: FloatArray,
               candidates: Sequence[tuple[str, FloatArray]], frame: int | None = None) -> str:
        """Front and side views of the truth and of each candidate coloured by its error, at
        ``frame`` (default the middle one); returns the markdown image line."""
        k = len(truth) // 2 if frame is None else frame
        lo, hi = truth[k].min(0), truth[k].max(0)
        centre = (lo + hi) / 2
        half = 0.5 * float((hi - lo).max()) + 0.12
        colour = np.broadcast_to(np.asarray(TRUTH_COLOUR), (truth.shape[1], 3))
        tiles, labels = [], []
        body_mesh = grey_mesh(body[k], self.body.faces)
        for view in ("front", "side"):
            tiles.append(rasterise([body_mesh, DrawMesh(truth[k], faces, colour)], view,
                                   centre, half, 300))
            labels.append(f"simulation ({view})")
        for label, verts in candidates:
            err = vertex_errors_mm(verts[k:k + 1], truth[k:k + 1])[0]
            for view in ("front", "side"):
                tiles.append(rasterise([body_mesh, error_mesh(verts[k], faces, err)], view,
                                       centre, half, 300))
                labels.append(f"{label} ({view}) {err.mean():.1f} mm")
        path = self.render_dir / f"{name}.png"
        save_panel(path, tiles, labels, f"{title}, frame {k}")
        rel = path.relative_to(self.out_md.parent) if path.is_relative_to(self.out_md.parent) \
            else path
        return f"![{title}]({rel.as_posix()})"


def nearest(train: Sequence[ClothSequence], truth: FloatArray) -> tuple[str, float]:
    """The training sequence closest to ``truth`` (frame-aligned mean vertex error), mm."""
    errors = {s.name: mean_vertex_error_mm(s.clothing.vertices, truth) for s in train}
    name = min(errors, key=errors.__getitem__)
    return name, errors[name]


#: A simulation whose longest edge stretches beyond this, or whose cloth sinks deeper into the
#: body than :data:`POOR_PENETRATION_MM`, is flagged as poor in the report.
POOR_STRETCH = 1.5
POOR_PENETRATION_MM = 2.0


def poor(report: Mapping[str, Any]) -> bool:
    """Whether a simulation report is of doubtful quality (see :data:`POOR_STRETCH`)."""
    return bool(report["stretch_max"] > POOR_STRETCH
                or report["penetration_mm_max"] > POOR_PENETRATION_MM)


def quality_text(name: str, report: Mapping[str, Any]) -> str:
    """``name (longest edge ...x its rest length, cloth up to ... mm inside the body)``."""
    return (f"{name} (longest edge {report['stretch_max']:.2f}x its rest length, cloth up to "
            f"{report['penetration_mm_max']:.1f} mm inside the body)").lstrip()


def sim_quality_lines(simulated: Sequence[Simulated]) -> list[str]:
    flagged = [quality_text(f"{p.label}/{n}", r) for p in simulated for n, r in p.reports.items()
               if poor(r)]
    worst = max(r["stretch_max"] for p in simulated for r in p.reports.values())
    lines = [
        (f"Flagged (stretch above {POOR_STRETCH:g}x or penetration above "
         f"{POOR_PENETRATION_MM:g} mm): " + "; ".join(flagged) + "." if flagged else
         f"No simulation stretched an edge beyond {worst:.2f}x its rest length or sank more "
         f"than {POOR_PENETRATION_MM:g} mm into the body."),
        "",
        "| dataset | sequence | s/frame | max penetration (mm) | inside (mean %) | "
        "stretch mean | stretch max |",
        "|---|---|---|---|---|---|---|",
    ]
    for part in simulated:
        for name, r in part.reports.items():
            lines.append(
                f"| {part.label} | {name} | {r['seconds_per_frame']:.3f} | "
                f"{r['penetration_mm_max']:.2f} | {100 * r['inside_fraction_mean']:.2f} | "
                f"{r['stretch_mean']:.4f} | {r['stretch_max']:.3f} |")
    return lines


# ---------------------------------------------------------------------------- §5.1 body shape


def section_shape(s: Setup, drive: Drive | None = None) -> list[str]:
    """Train on three body shapes, synthesize on a new one (under ``drive``, default a 1 m/s
    walk)."""
    drive = drive or s.walk_drive(gait(1.0), "1 m/s walk")
    pose, translation = drive.pose, drive.translation
    length, width = BASE_SIZE
    skirt = s.skirt(length, width)
    describe = {"motion": drive.describe,
                "garments": {"skirt": {"length": length, "width": width, "rings": RINGS,
                                       "around": AROUND, "built_on": "neutral shape"}}}
    case = SimulationCase("skirt", skirt, MATERIAL_PRESETS["cotton"])
    parts = []
    for name, shape in {**TRAIN_SHAPES, "new_shape": NEW_SHAPE}.items():
        sim = s.simulate(f"shape/{name}", [case], shape=shape, pose=pose,
                         translation=translation, parameters=(), describe=describe)
        seq = sim.dataset.sequences[0]
        parts.append(ClothSequence(name, seq.clothing, seq.body, seq.parameters))
    train = Dataset(tuple(parts[:-1]), name="shapes")
    truth = parts[-1].clothing.vertices
    model = s.train("shape", train, s.config())
    pred = s.synth("shape", model, pose, translation, shape=NEW_SHAPE)
    err = mean_vertex_error_mm(pred, truth)

    near_name, near_err = nearest(train.sequences, truth)
    near = next(q for q in train.sequences if q.name == near_name)
    body = s.body
    dst_t = body.joint_transforms(NEW_SHAPE, pose, translation)
    dst_rest = body.rest_vertices(NEW_SHAPE)
    layer = model.offset_layer()
    carried_err = {}
    carried_seq = {}
    for q in train.sequences:
        src_t = body.joint_transforms(q.body.shape, pose, translation)
        c = carried(layer, q.clothing.vertices, src_t, body.rest_vertices(q.body.shape),
                    dst_t, dst_rest)
        carried_seq[q.name] = c
        carried_err[q.name] = mean_vertex_error_mm(c, truth)
    best_carried = min(carried_err, key=carried_err.__getitem__)
    # rigid baseline: the nearest training simulation moved so that its waistband's centroid
    # follows the new body's (skinned) waistband centroid, frame by frame
    new_skinned = skinned(body, skirt, NEW_SHAPE, dst_t)
    src_skinned = skinned(body, skirt, near.body.shape,
                          body.joint_transforms(near.body.shape, pose, translation))
    shift = new_skinned[:, :AROUND].mean(1) - src_skinned[:, :AROUND].mean(1)
    moved = near.clothing.vertices + shift[:, None]
    moved_err = mean_vertex_error_mm(moved, truth)
    skin_err = mean_vertex_error_mm(new_skinned, truth)

    rows = [
        ("clothlayer model: trained on the 3 shapes, synthesized on the new shape", err),
        (f"nearest training simulation as it is ({near_name})", near_err),
        (f"nearest training simulation translated with the waistband ({near_name})", moved_err),
        ("a training simulation's own offsets carried onto the new body, frame by frame "
         f"(best of 3: {best_carried})", carried_err[best_carried]),
        ("the garment skinned to the new body (no simulation, no model)", skin_err),
    ]
    s.findings["shape"] = rows
    image = s.render("shape", "New body shape", truth, parts[-1].clothing.faces,
                     s.posed_body(NEW_SHAPE, pose, translation),
                     [("model", pred), (f"nearest ({near_name})", near.clothing.vertices)])
    beaten = [label for label, e in rows[1:] if err < e]
    lines = [
        "## Body shape (§5.1): train on 3 shapes, synthesize on a new one",
        "",
        "Simulated: the cotton skirt (length 0.45, width 1.6, built on the neutral body and "
        f"placed on each shape by its binding) under the same {drive.text} on three training "
        "shapes and on a new shape: "
        + "; ".join(f"{n} {_shape_text(v)}" for n, v in TRAIN_SHAPES.items())
        + f"; new {_shape_text(NEW_SHAPE)} (other phenotypes neutral 0.5).",
        "",
        "Trained: one model on the three training sequences (motion parameters only; the shape "
        "enters through the offset layer: offsets are added to the new body's associated rest "
        "points and reposed with its transforms).",
        "",
        "| against the new shape's simulation | mean vertex error (mm) |",
        "|---|---|",
        *[f"| {label} | {e:.2f} |" for label, e in rows],
        "",
        f"The model's error on the new shape is {err:.2f} mm (E_train "
        f"{model.manifest['metrics']['E_train_mm']:.2f} mm); it is below "
        f"{len(beaten)} of the {len(rows) - 1} baselines"
        + (f" ({'; '.join(beaten)})." if beaten else ".")
        + " The carried-offsets row is what the model would reach by memorising one training "
        "shape exactly; the nearest-sequence rows pick the training shape with the lowest "
        "error against the truth (an oracle choice, in the baselines' favour).",
        "",
        image,
        "",
    ]
    return lines


def _shape_text(shape: Mapping[str, float]) -> str:
    return "(" + ", ".join(f"{k} {v:g}" for k, v in shape.items()) + ")"


# ---------------------------------------------------------------------------- §5.1 dynamics


def cmu_clip(s: Setup) -> tuple[FloatArray, FloatArray, float] | None:
    """:data:`CMU_CLIP` retargeted onto the body, resampled to 30 fps, starting at the origin."""
    path, start_s = CMU_CLIP
    if not path.exists():
        return None
    motion = read_bvh(path, body=s.body, units="m")
    step = max(int(round(motion.fps / FPS)), 1)
    idx = int(round(start_s * motion.fps)) + step * np.arange(s.frames)
    if idx[-1] >= motion.n_frames:
        return None
    translation = motion.translation[idx].copy()
    translation[:, :2] -= translation[0, :2]
    return motion.pose[idx], translation, motion.fps


def section_dynamics(s: Setup) -> list[str]:
    """Train on four walks, predict a held-out walk and a motion-capture clip."""
    length, width = BASE_SIZE
    skirt = s.skirt(length, width)
    case = SimulationCase("skirt", skirt, MATERIAL_PRESETS["cotton"])
    garments = {"skirt": {"length": length, "width": width, "rings": RINGS, "around": AROUND}}
    seqs: dict[str, ClothSequence] = {}
    motions: dict[str, tuple[FloatArray, FloatArray]] = {}
    described: dict[str, dict[str, Any]] = {}
    for speed in (*TRAIN_SPEEDS, HELD_SPEED):
        motions[f"walk_{speed:g}"] = s.motion(gait(speed))
        described[f"walk_{speed:g}"] = {"walk": gait(speed).to_dict()}
    clip = cmu_clip(s)
    clip_name = f"cmu_{CMU_CLIP[0].stem}"
    if clip is not None:
        motions[clip_name] = clip[:2]
        described[clip_name] = {"bvh": CMU_CLIP[0].name, "start_s": CMU_CLIP[1]}
    for name, (pose, translation) in motions.items():
        sim = s.simulate(f"dynamics/{name}", [case], pose=pose, translation=translation,
                         parameters=(), describe={"motion": described[name],
                                                  "garments": garments})
        q = sim.dataset.sequences[0]
        seqs[name] = ClothSequence(name, q.clothing, q.body, q.parameters)
    train_names = [f"walk_{v:g}" for v in TRAIN_SPEEDS]
    held_names = [f"walk_{HELD_SPEED:g}"] + ([clip_name] if clip is not None else [])
    train = Dataset(tuple(seqs[n] for n in train_names), name="walks")
    model = s.train("dynamics", train, s.config())
    body = s.body
    rest = body.rest_vertices({})
    layer = model.offset_layer()
    labels = ["clothlayer model: trained on the 4 walks",
              "nearest training simulation, frame-aligned, as it is",
              "a training simulation's offsets carried onto the held-out motion, frame-aligned "
              "(best of 4)",
              "quasi-static layer: the model's mean offsets on every frame (no dynamics)",
              "the garment skinned to the body (no simulation, no model)"]
    columns: dict[str, list[str]] = {}
    errors: dict[str, list[float]] = {}
    images = []
    for held in held_names:
        pose, translation = motions[held]
        truth = seqs[held].clothing.vertices
        pred = s.synth(f"dynamics {held}", model, pose, translation)
        dst_t = body.joint_transforms({}, pose, translation)
        near_name, near_err = nearest(train.sequences, truth)
        carried_err = {}
        for q in train.sequences:
            assert q.body.pose is not None and q.body.translation is not None
            src_t = body.joint_transforms({}, q.body.pose, q.body.translation)
            carried_err[q.name] = mean_vertex_error_mm(
                carried(layer, q.clothing.vertices, src_t, rest, dst_t, rest), truth)
        best = min(carried_err, key=carried_err.__getitem__)
        static = quasi_static(model, dst_t, rest)
        errs = [mean_vertex_error_mm(pred, truth), near_err, carried_err[best],
                mean_vertex_error_mm(static, truth),
                mean_vertex_error_mm(skinned(body, skirt, {}, dst_t), truth)]
        errors[held] = errs
        n_warn = int(s.timings[-1][2])
        columns[held] = [f"{errs[0]:.2f} ({n_warn} range warnings)",
                         f"{near_err:.2f} ({near_name})", f"{carried_err[best]:.2f} ({best})",
                         f"{errs[3]:.2f}", f"{errs[4]:.2f}"]
        near = next(q for q in train.sequences if q.name == near_name)
        images.append(s.render(f"dynamics_{held}", f"Held-out motion {held}", truth,
                               seqs[held].clothing.faces, s.posed_body({}, pose, translation),
                               [("model", pred), ("quasi-static", static),
                                (f"nearest ({near_name})", near.clothing.vertices)]))
    held_gait = gait(HELD_SPEED)
    speeds = {n: float(np.linalg.norm(motions[n][1][-1, :2] - motions[n][1][0, :2])
                       / ((s.frames - 1) / FPS)) for n in motions}
    sentences = []
    reports = {p.label.split("/", 1)[1]: next(iter(p.reports.values()))
               for p in s.simulated if p.label.startswith("dynamics/")}
    for held in held_names:
        if poor(reports[held]):
            sentences.append(
                f"The simulation of {held} itself is doubtful "
                + quality_text("", reports[held])
                + "; the errors in its column measure against that simulation (see its "
                "render).")
        errs = errors[held]
        beaten = [labels[i] for i in range(1, len(labels)) if errs[0] < errs[i]]
        sentences.append(
            f"On {held} the prediction ({errs[0]:.2f} mm) is below {len(beaten)} of the "
            f"{len(labels) - 1} baselines" + (f" ({'; '.join(beaten)})." if beaten else "."))
    lines = [
        "## Dynamics (§5.1): train on 4 walks, predict held-out motions",
        "",
        "Simulated: the cotton skirt (length 0.45, width 1.6) on the neutral body under "
        "procedural walks at " + ", ".join(f"{v:g}" for v in (*TRAIN_SPEEDS, HELD_SPEED))
        + " m/s; cadence, hip, knee and arm swing grow with speed (cadence 0.6 + 0.25 v Hz, "
        "hip amplitude 0.25 + 0.2 v rad, knee 0.4 + 0.3 v rad, arm 0.15 + 0.2 v rad; the "
        f"held-out walk: cadence {held_gait.cadence:.3f} Hz, hip {held_gait.hip_amplitude:.2f}"
        f" rad, knee {held_gait.knee_amplitude:.2f} rad)"
        + (f", and a motion-capture clip: CMU `{CMU_CLIP[0].name}` (retargeted by "
           f"`clothlayer.bvh.read_bvh`), {s.frames} frames from {CMU_CLIP[1]:g} s, every "
           f"{int(round(clip[2] / FPS))}th frame of {clip[2]:.0f} fps, mean ground speed "
           f"{speeds[clip_name]:.2f} m/s." if clip is not None else
           "; the CMU clip was not found, so only the procedural walk is held out."),
        "",
        f"Trained: one model on the 4 training walks ({', '.join(train_names)}; motion "
        "parameters: root speed and velocity, up vector, angles and angular velocities of the "
        "moving joints). Predicted: " + " and ".join(held_names) + ".",
        "",
        "| against the held-out motion's simulation, mean vertex error (mm) | "
        + " | ".join(held_names) + " |",
        "|---|" + "---|" * len(held_names),
        *[f"| {label} | " + " | ".join(columns[h][i] for h in held_names) + " |"
          for i, label in enumerate(labels)],
        "",
        " ".join(sentences) + f" E_train {model.manifest['metrics']['E_train_mm']:.2f} mm. "
        "The raw nearest sequence walks a different path, so it is far off by construction; "
        "the carried-offsets row removes that (the training simulation's body-relative "
        "garment, frame by frame, on the held-out body motion) and is the fair "
        "nearest-neighbour baseline. The motion-capture clip is outside the family of the "
        "training walks (other joint angles and timing), an extrapolation.",
        "",
    ]
    for image in images:
        lines += [image, ""]
    return lines


# ---------------------------------------------------------------------------- §5.2 material


def held_out(s: Setup, sim_dataset: Dataset, held: str, config: TrainingConfig,
             pose: FloatArray, translation: FloatArray
             ) -> tuple[float, float, float, FloatArray, str]:
    """(prediction error, nearest training sequence's error, E_train, prediction, nearest)."""
    train = Dataset(tuple(q for q in sim_dataset.sequences if q.name != held))
    truth = next(q for q in sim_dataset.sequences if q.name == held)
    model = s.train(f"held out {held}", train, config)
    pred = s.synth(f"held out {held}", model, pose, translation,
                   parameters=truth.parameters)
    near_name, near_err = nearest(train.sequences, truth.clothing.vertices)
    return (mean_vertex_error_mm(pred, truth.clothing.vertices), near_err,
            float(model.manifest["metrics"]["E_train_mm"]), pred, near_name)


def section_material(s: Setup, drive: Drive | None = None, held: Sequence[str] = (),
                     sample: bool = True) -> list[str]:
    """Train on 7 material presets, predict the 8th: each of ``held`` (default every preset)
    in turn, under ``drive`` (default a 0.7 m/s walk); ``sample``: also synthesize new
    materials sampled in the reduced space."""
    drive = drive or s.walk_drive(WalkParameters(speed=0.7), "0.7 m/s walk")
    held = tuple(held) or tuple(MATERIAL_PRESETS)
    pose, translation = drive.pose, drive.translation
    length, width = BASE_SIZE
    skirt = s.skirt(length, width)
    cases = [SimulationCase(name, skirt, m) for name, m in MATERIAL_PRESETS.items()]
    mats = s.simulate("material", cases, pose=pose, translation=translation,
                      parameters=("material",),
                      describe={"motion": drive.describe,
                                "garments": {c.name: {"length": length, "width": width,
                                                      "rings": RINGS, "around": AROUND}
                                             for c in cases}})
    config = s.config(reduce_parameters={"material": 4}, **NOISE)
    rows = []
    image = ""
    for name in held:
        err, near_err, e_train, pred, near_name = held_out(s, mats.dataset, name, config, pose,
                                                           translation)
        rows.append((name, err, near_err, e_train))
        if name == held[held.index("cotton") if "cotton" in held else 0]:
            truth = next(q for q in mats.dataset.sequences if q.name == name).clothing
            near = next(q for q in mats.dataset.sequences if q.name == near_name).clothing
            image = s.render(f"material_{name}", f"Held-out material: {name}", truth.vertices,
                             truth.faces, s.posed_body({}, pose, translation),
                             [("model", pred), (f"nearest ({near_name})", near.vertices)])

    s.findings["material"] = rows
    wins = sum(err < near for _, err, near, _ in rows)
    lines = [
        "## Material (§5.2): train on 7 presets, predict the 8th",
        "",
        f"Simulated: the skirt (length 0.45, width 1.6) on the neutral body, {drive.text}, in "
        "the 8 material presets. Material vector: log10 of the 8 solver parameters, reduced "
        f"to 4 by PCA; Gaussian noise {NOISE['parameter_noise']} (in units of the spread) on "
        f"the material inputs, {NOISE['noise_copies']} noisy copies. Errors are mean vertex "
        "errors over all frames against the held-out simulation.",
        "",
        "| held out | predicted (mm) | nearest training sequence (mm) | E_train (mm) |",
        "|---|---|---|---|",
        *[f"| {n} | {e:.2f} | {ne:.2f} | {et:.2f} |" for n, e, ne, et in rows],
        "",
        f"The prediction beats the nearest training sequence for {wins} of {len(rows)} "
        "held-out presets."
        + (" The end members (the lightest and the stiffest) are extrapolations."
           if len(held) == len(MATERIAL_PRESETS) else ""),
        "",
        image,
        "",
    ]
    if not sample:
        return lines
    # sample new materials in the reduced space and synthesize them (§5.2, Fig. 8)
    model = s.train("material (all 8)", mats.dataset, config)
    mean, comps = model.parameter_reduction["material"]
    rng = np.random.default_rng(0)
    coords = np.stack([comps @ (np.asarray(q.parameters["material"]) - mean)
                       for q in mats.dataset.sequences])
    samples = rng.uniform(coords.min(0), coords.max(0), size=(3, len(comps)))
    sampled = []
    for c in samples:
        vec = mean + comps.T @ c
        out = synthesize(model, pose=pose, translation=translation, fps=FPS,
                         parameters={"material": vec.tolist()})
        closest = min(mean_vertex_error_mm(q.clothing.vertices, out.clothing.vertices)
                      for q in mats.dataset.sequences)
        sampled.append((np.round(c, 2).tolist(), closest, len(out.warnings)))
    return [
        *lines,
        "New materials sampled uniformly in the box of the 4-D reduced space and synthesized "
        "(distance to the closest simulated sequence, and the number of range warnings):",
        "",
        "| reduced coordinates | closest simulated sequence (mm) | warnings |",
        "|---|---|---|",
        *[f"| {c} | {d:.2f} | {n} |" for c, d, n in sampled],
        "",
    ]


# ---------------------------------------------------------------------------- §5.3 fit


def section_fit(s: Setup) -> list[str]:
    pose, translation = s.motion(WalkParameters(speed=0.7))
    sizes = [(0.35, 1.4), (0.40, 1.6), (0.45, 1.8), (0.50, 2.0), (0.55, 2.2)]
    cases, garments = [], {}
    for i, (length, width) in enumerate(sizes):
        g = s.skirt(length, width)
        cases.append(SimulationCase(f"size_{i}", g, MATERIAL_PRESETS["cotton"],
                                    fit=skirt_fit(g, s.body, s.rest, AROUND)))
        garments[f"size_{i}"] = {"length": length, "width": width, "rings": RINGS,
                                 "around": AROUND}
    fits = s.simulate("fit", cases, pose=pose, translation=translation, parameters=("fit",),
                      describe={"motion": {"walk": WalkParameters(speed=0.7).to_dict()},
                                "garments": garments})
    config = s.config(**NOISE)
    rows, image = [], ""
    for i in (1, 2, 3):
        name = f"size_{i}"
        err, near_err, e_train, pred, near_name = held_out(s, fits.dataset, name, config, pose,
                                                           translation)
        rows.append((name, err, near_err, e_train))
        if i == 2:
            truth = next(q for q in fits.dataset.sequences if q.name == name).clothing
            near = next(q for q in fits.dataset.sequences if q.name == near_name).clothing
            image = s.render("fit_size_2", "Held-out size: size_2", truth.vertices,
                             truth.faces, s.posed_body({}, pose, translation),
                             [("model", pred), (f"nearest ({near_name})", near.vertices)])
    wins = sum(err < near for _, err, near, _ in rows)
    return [
        "## Fit (§5.3): one skirt in 5 sizes, train on 4, predict the held-out one",
        "",
        "Simulated: the cotton skirt in 5 sizes, 0.7 m/s walk. Sizes are measured ratios: "
        "skirt length / waist-to-floor distance, hem circumference / hip girth.",
        "",
        "| held out | fit (length, width) | predicted (mm) | nearest training (mm) | "
        "E_train (mm) |",
        "|---|---|---|---|---|",
        *[f"| {n} | {fits.reports[n]['fit']['length']:.3f}, "
          f"{fits.reports[n]['fit']['width']:.3f} | {e:.2f} | {ne:.2f} | {et:.2f} |"
          for n, e, ne, et in rows],
        "",
        f"The prediction beats the nearest training size for {wins} of {len(rows)} held-out "
        "sizes.",
        "",
        image,
        "",
    ]


# ---------------------------------------------------------------------------- material x fit


def section_grid(s: Setup) -> list[str]:
    """Material and fit in one model; one group changed at a time (cross-talk)."""
    pose, translation = s.motion(WalkParameters(speed=0.7))
    transforms = s.body.joint_transforms({}, pose, translation)
    cases, garments = [], {}
    for li, length in enumerate(GRID_LENGTHS):
        for wi, width in enumerate(GRID_WIDTHS):
            g = s.skirt(length, width)
            fit = skirt_fit(g, s.body, s.rest, AROUND)
            for mat in GRID_MATERIALS:
                name = f"{mat}_L{li}W{wi}"
                cases.append(SimulationCase(name, g, MATERIAL_PRESETS[mat], fit=fit))
                garments[name] = {"length": length, "width": width, "rings": RINGS,
                                  "around": AROUND}
    grid = s.simulate("grid", cases, pose=pose, translation=translation,
                      parameters=("material", "fit"),
                      describe={"motion": {"walk": WalkParameters(speed=0.7).to_dict()},
                                "garments": garments})
    by_name = {q.name: q for q in grid.dataset.sequences}
    train = Dataset(tuple(q for q in grid.dataset.sequences if q.name != GRID_HELD))
    config = s.config(reduce_parameters={"material": len(GRID_MATERIALS) - 1}, **NOISE)
    model = s.train("grid", train, config)
    pred = {name: s.synth(f"grid {name}", model, pose, translation,
                          parameters=q.parameters) for name, q in by_name.items()}
    truth = by_name[GRID_HELD].clothing.vertices
    err = mean_vertex_error_mm(pred[GRID_HELD], truth)
    near_name, near_err = nearest(train.sequences, truth)
    d_sim = {n: descriptors(q.clothing.vertices, transforms, AROUND) for n, q in by_name.items()}
    d_pred = {n: descriptors(v, transforms, AROUND) for n, v in pred.items()}
    keys = ("length", "hem_width", "swing")

    changes: dict[str, list[tuple[str, str]]] = {
        f"hem width {GRID_WIDTHS[0]:g} -> {GRID_WIDTHS[1]:g}": [
            (f"{m}_L{li}W0", f"{m}_L{li}W1") for m in GRID_MATERIALS for li in (0, 1)],
        f"length {GRID_LENGTHS[0]:g} -> {GRID_LENGTHS[1]:g}": [
            (f"{m}_L0W{wi}", f"{m}_L1W{wi}") for m in GRID_MATERIALS for wi in (0, 1)],
        f"material {GRID_MATERIALS[0]} -> {GRID_MATERIALS[-1]}": [
            (f"{GRID_MATERIALS[0]}_L{li}W{wi}", f"{GRID_MATERIALS[-1]}_L{li}W{wi}")
            for li in (0, 1) for wi in (0, 1)],
    }
    table = ["| change (pairs of cells) | Δ length: predicted / simulated (mm) | "
             "Δ hem width: predicted / simulated (mm) | Δ swing: predicted / simulated (mm) | "
             "whole garment: mean vertex distance between the two cells, predicted / "
             "simulated (mm) |",
             "|---|---|---|---|---|"]
    moved: dict[str, tuple[float, float]] = {}
    effects: dict[str, dict[str, tuple[float, float]]] = {}
    for label, pairs in changes.items():
        eff = {}
        for k in keys:
            dp = float(np.mean([d_pred[b][k] - d_pred[a][k] for a, b in pairs]))
            ds = float(np.mean([d_sim[b][k] - d_sim[a][k] for a, b in pairs]))
            eff[k] = (dp, ds)
        effects[label] = eff
        moved[label] = (
            float(np.mean([mean_vertex_error_mm(pred[a], pred[b]) for a, b in pairs])),
            float(np.mean([mean_vertex_error_mm(by_name[a].clothing.vertices,
                                                by_name[b].clothing.vertices)
                           for a, b in pairs])))
        table.append(f"| {label} ({len(pairs)}) | "
                     + " | ".join(f"{eff[k][0]:+.1f} / {eff[k][1]:+.1f}" for k in keys)
                     + f" | {moved[label][0]:.1f} / {moved[label][1]:.1f} |")
    wlab, llab, mlab = list(changes)
    held_desc = " ".join(
        f"{k.replace('_', ' ')} {d_pred[GRID_HELD][k]:.1f} predicted vs "
        f"{d_sim[GRID_HELD][k]:.1f} simulated;" for k in keys)
    image = s.render("grid_held_out", f"Held-out grid cell: {GRID_HELD}", truth,
                     by_name[GRID_HELD].clothing.faces, s.posed_body({}, pose, translation),
                     [("model", pred[GRID_HELD]),
                      (f"nearest ({near_name})", by_name[near_name].clothing.vertices)])

    # the descriptor each change is meant to move, and how the others moved (cross-talk)
    intended = {wlab: "hem_width", llab: "length", mlab: "swing"}
    owner = {k: c for c, k in intended.items()}
    reproduced = "; ".join(
        f"{c.split(' ')[0] if not c.startswith('hem') else 'hem width'} "
        f"{effects[c][k][0]:+.1f} mm predicted vs {effects[c][k][1]:+.1f} mm simulated "
        f"({100 * effects[c][k][0] / effects[c][k][1]:.0f} %)"
        if abs(effects[c][k][1]) > 1e-9 else f"{c}: no simulated change"
        for c, k in intended.items())
    spurious = []
    for c in changes:
        for k in keys:
            if k == intended[c]:
                continue
            dp, ds = effects[c][k]
            ref = abs(effects[owner[k]][k][1])
            spurious.append((abs(dp - ds), c, k, dp, ds, ref))
    spurious.sort(reverse=True)
    worst = spurious[0]
    sim_cross = max(spurious, key=lambda x: abs(x[4]))
    crosstalk = (
        f"Intended effects (each change on its own descriptor): {reproduced}. Cross-talk "
        f"(the other descriptors): the model's change differs from the simulation's by at "
        f"most {worst[0]:.1f} mm ({worst[1]} on {worst[2].replace('_', ' ')}: "
        f"{worst[3]:+.1f} predicted vs {worst[4]:+.1f} simulated, "
        f"{100 * worst[0] / max(worst[5], 1e-9):.1f} % of the simulated effect of "
        f"{owner[worst[2]]} on that descriptor); the median of the "
        f"{len(spurious)} off-diagonal discrepancies is "
        f"{np.median([x[0] for x in spurious]):.1f} mm. The largest simulated cross-talk "
        f"({sim_cross[1]} on {sim_cross[2].replace('_', ' ')}, {sim_cross[4]:+.1f} mm) is in "
        f"the simulations themselves, a coupling of the garment's sizing; the model gives "
        f"{sim_cross[3]:+.1f} mm.")
    swing_base = float(np.mean([d_sim[a]['swing'] for a, _ in changes[mlab]]))
    crosstalk += (
        f" Changing the material moves the whole simulated garment by {moved[mlab][1]:.1f} mm"
        f" on average (predicted {moved[mlab][0]:.1f} mm) and its simulated swing by "
        f"{effects[mlab]['swing'][1]:+.1f} mm (of {swing_base:.1f} mm)"
        + (": the material changes the garment in ways these three descriptors do not "
           "capture." if abs(effects[mlab]['swing'][1]) < 0.25 * moved[mlab][1] else "."))

    e_train = float(model.manifest["metrics"]["E_train_mm"])
    return [
        "## Material and fit in one model: change one group at a time",
        "",
        f"Simulated: {len(cases)} sequences on the neutral body, 0.7 m/s walk: materials "
        f"{', '.join(GRID_MATERIALS)} x skirt lengths {', '.join(f'{v:g}' for v in GRID_LENGTHS)}"
        f" x hem widths {', '.join(f'{v:g}' for v in GRID_WIDTHS)} (target ratios; the fit "
        "parameters are the measured ratios of each garment). Cell names: "
        "`<material>_L<length index>W<width index>`.",
        "",
        f"Trained: one model with parameters (material, fit) on {len(train.sequences)} cells, "
        f"{GRID_HELD} held out; material reduced to {len(GRID_MATERIALS) - 1} by PCA, noise as "
        f"in §5.2 on both groups. E_train {e_train:.2f} mm.",
        "",
        "Held-out cell:",
        "",
        "| held out | predicted (mm) | nearest training cell (mm) |",
        "|---|---|---|",
        f"| {GRID_HELD} | {err:.2f} | {near_err:.2f} ({near_name}) |",
        "",
        f"Descriptors of the held-out cell, mm: {held_desc}",
        "",
        "Descriptors measured on the meshes, in the root (pelvis) frame: *length* = waist "
        "ring to hem ring height, *hem width* = hem circumference, both time-means; *swing* = "
        "RMS of the hem vertices' temporal standard deviation (meant to show the material). "
        "Each "
        "row changes one group between grid cells and averages the change of every "
        "descriptor over the pairs; 'predicted' synthesizes both cells with the model, "
        "'simulated' measures the two simulations.",
        "",
        *table,
        "",
        crosstalk,

        "",
        image,
        "",
    ]


# ---------------------------------------------------------------------------- main

SECTIONS = {"shape": section_shape, "dynamics": section_dynamics, "material": section_material,
            "fit": section_fit, "grid": section_grid}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="12 frames, short preroll, few MLP iterations; writes under /tmp")
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help=f"comma-separated subset of {', '.join(SECTIONS)}")
    ap.add_argument("--out", type=Path, default=None, help="markdown file to write")
    args = ap.parse_args(argv)
    started = time.perf_counter()
    chosen = [x.strip() for x in args.sections.split(",") if x.strip()]
    unknown = sorted(set(chosen) - set(SECTIONS))
    if unknown:
        ap.error(f"unknown sections {unknown}")
    default_out = (Path("/tmp/clothlayer_simulated_quick/simulated.md") if args.quick
                   else REPO / "docs" / "results" / "simulated.md")
    out_md = args.out or default_out
    body = load_body_model(f"anny:{TOPOLOGY}")
    setup = Setup(
        body=body, rest=body.rest_vertices({}), frames=12 if args.quick else 36,
        sim={"substeps": 10, "iterations": 5, "preroll_frames": 6 if args.quick else 20},
        max_iterations=150 if args.quick else 800, out_md=out_md,
        render_dir=out_md.parent / out_md.stem)
    sections: list[str] = []
    for name in chosen:
        log(f"section {name}")
        t0 = time.perf_counter()
        sections += SECTIONS[name](setup)
        log(f"section {name} done in {time.perf_counter() - t0:.0f} s")

    n_sets = len(setup.simulated)
    n_reused = sum(p.reused for p in setup.simulated)
    n_seq = sum(len(p.reports) for p in setup.simulated)
    sim_rate = [r["seconds_per_frame"] for p in setup.simulated for r in p.reports.values()]
    sim_total = sum(r["seconds"] for p in setup.simulated for r in p.reports.values())
    synth_ms = [ms for _, ms, _ in setup.timings]
    n_warned = sum(w > 0 for _, _, w in setup.timings)
    total = time.perf_counter() - started
    versions = ", ".join(sorted({str(r.get("newton_version", "?")) for p in setup.simulated
                                 for r in p.reports.values()}))
    lines = [
        "# Simulated data: the paper's applications measured against simulation (§5)",
        "",
        f"Generated by `bench/simulated_report.py`{' --quick' if args.quick else ''} on "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} in {total:.0f} s "
        f"({n_reused} of {n_sets} simulated datasets reused from the cache "
        f"`{cache_root()}`, {n_sets - n_reused} simulated in this run). Body: Anny "
        f"`{TOPOLOGY}` ({body.n_vertices:,} vertices). Motion: procedural walks, "
        f"{setup.frames} frames at {FPS:g} fps after a {setup.sim['preroll_frames']}-frame "
        f"settling preroll. Garment: A-line skirt, {RINGS} x {AROUND} = {RINGS * AROUND} "
        f"vertices. Solver: newton {versions} SolverVBD on the CPU, {setup.sim['substeps']} "
        f"substeps x "
        f"{setup.sim['iterations']} iterations. Models: 40 PCA components, MLP "
        f"(60, 80), at most {setup.max_iterations} L-BFGS iterations, all frames of the "
        "training sequences used for training. Every error is the mean vertex error (mm) "
        "over all frames and vertices against the simulation of the same case; renders are "
        "coloured by per-vertex error, blue 0 mm to red >= 50 mm, body in grey.",
        "",
        f"Timings: simulation {np.median(sim_rate):.3f} s per frame (median over {n_seq} "
        f"sequences, preroll included, measured when simulated; {sim_total:.0f} s of "
        f"solver time for all {n_seq}); synthesis "
        f"{np.median(synth_ms):.1f} ms per frame (median over {len(synth_ms)} syntheses, "
        f"motion features, MLP, PCA and reposing); {n_warned} of them raised range warnings.",
        "",
        *sections,
    ]
    setup.write(lines + ["## Simulation quality", "", *sim_quality_lines(setup.simulated), ""],
                total)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
