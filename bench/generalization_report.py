"""Issue 20's generalization benchmark: writes ``docs/results/generalization.md``.

Synthesis judged on motions, a body shape and a material it was not trained on, against their
own simulations (newton, as ``clothlayer simulate`` simulates them):

- Motion, leave one clip out: a skirt, a dress (``clothlayer simulate``'s default sizes and
  16 x 48 ring grid) and a MakeHuman suit (bound to ``anny-full``, pinned at the top of each
  piece) on the small Anny body under windows of the motion library (:data:`LIBRARY`: CMU and
  CMU-on-Character-Creator clips; walks, run, jump, bend, dance, two dribbles). For every
  held-out clip (:data:`HELD_OUT`) a model is trained on the simulations of every other clip
  (never on a window of the same file: :func:`folds`) and compared on the held-out clip's
  simulation with the quasi-static layer, the offsets of the nearest training clip carried
  onto the held-out motion and the skinned garment.
- Body shape and material: ``simulated_report``'s sections (three training shapes and a new
  one; seven material presets and a held-out one) under a mocap window instead of a walk.

Every synthesized result carries its quality report (:mod:`clothlayer.synthesis.quality`);
the report lists them, the simulation quality of every simulated sequence, the fastest
synthesized vertex against the fastest simulated vertex of the training data, renders of the
worst frame, and issue 20's targets with whether each is met.

Simulations are cached (``bench/_simulated.py``, keyed by every setting and the simulator's
code, explosions included); a second run reuses them. Simulating everything (39 sequences of
at most 90 frames, 7 of them exploding) took 9.6 min on 2 shared cores at load 2-3, a run on
the cache 3.3 min. Run (``nice`` and one thread on a shared machine)::

    OMP_NUM_THREADS=1 nice -n 19 .venv/bin/python bench/generalization_report.py
    ... bench/generalization_report.py --quick    # 14 frames, 3 clips; writes under /tmp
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
from _common import REPO
from _simulated import cache_root, carried, quasi_static, skinned
from simulated_report import (
    FPS,
    POOR_PENETRATION_MM,
    TOPOLOGY,
    Drive,
    Setup,
    log,
    section_material,
    section_shape,
    sim_quality_lines,
)
from simulation_quality import SEQUENCES
from simulation_quality import motion as library_motion

from clothlayer.body import load_body_model
from clothlayer.body.anny_model import AnnyBody
from clothlayer.cli_simulate import _makehuman_path, _parse_window
from clothlayer.envelope import max_vertex_speed
from clothlayer.garment_sizes import DEFAULT_SIZES, sized_garment
from clothlayer.garments import GarmentBinding, clear_of_body, load_mhclo
from clothlayer.metrics import mean_vertex_error_mm, temporal_jitter_mm, vertex_errors_mm
from clothlayer.model import ClothingModel
from clothlayer.sequence import Dataset
from clothlayer.sequence import Sequence as ClothSequence
from clothlayer.simulation import MATERIAL_PRESETS, PinMode, SimulationCase, SimulationExploded
from clothlayer.synthesis.quality import QualityReport
from clothlayer.typed import BoolArray, FloatArray, IntArray

MOTION = Path(SEQUENCES["run_002_03"]).parent.parent
#: The motion library: name -> BVH window (``clothlayer simulate --bvh`` syntax). The windows
#: of ``bench/simulation_quality.py`` where it has one (the clip's fastest stretch), 2-3 s.
LIBRARY: dict[str, str] = {
    "walk_002_01": f"{MOTION}/cmu-cc/002_01.bvh",
    "run_002_03": SEQUENCES["run_002_03"],
    "jump_002_04": SEQUENCES["jump_002_04"],
    "bend_002_06": f"{MOTION}/cmu-cc/002_06.bvh:2s-5s",
    "dance_005_02": SEQUENCES["dance_005_02"],
    "dribble_006_02": f"{MOTION}/cmu-cc/006_02.bvh:1s-4s",
    "dribble_006_10": SEQUENCES["dribble_006_10"],
    "walk_007_12": f"{MOTION}/cmu-cc/007_12.bvh",
    "walk_131_01": SEQUENCES["cmu_131_01b"],
}
#: Clips held out in turn (the issue: at least six, the jump, the dance and a dribble).
HELD_OUT = ("jump_002_04", "dance_005_02", "dribble_006_10", "run_002_03", "bend_002_06",
            "walk_131_01", "walk_002_01")
QUICK_LIBRARY = ("walk_002_01", "jump_002_04", "dance_005_02")
QUICK_HELD_OUT = ("jump_002_04", "dance_005_02")
#: The garments: procedural kinds at ``clothlayer simulate``'s default size and resolution, and
#: ``makehuman:<name>``.
GARMENTS = ("skirt", "dress", "makehuman:female_casualsuit01")
RINGS, AROUND = 16, 48
#: The mocap window the body-shape and material sections simulate under.
SHAPE_MATERIAL_CLIP = "dribble_006_10"
#: The material held out (an interior preset: neither the lightest nor the stiffest).
HELD_MATERIALS = ("cotton", "wool")
#: The mean over held-out clips must be this far below the best baseline's (issue 20).
MEAN_MARGIN = 0.25
BASELINES = ("quasi-static layer", "carried offsets of the nearest training clip",
             "skinned garment")
#: Anny joints of the arms: a skirt or dress vertex associated with a body vertex these
#: dominate follows the hand (:func:`arm_associated`).
ARM_JOINTS = ("clavicle", "shoulder", "upperarm", "lowerarm", "wrist", "hand", "finger",
              "metacarpal")


def arm_associated(body: AnnyBody, model: ClothingModel) -> BoolArray:
    """Which garment vertices the model's offset layer ties to the arms with more than half
    their weight (body vertices dominated by an :data:`ARM_JOINTS` bone), ``(n_C,)``."""
    dominant = np.asarray(body.skinning_weights.argmax(axis=1)).ravel()
    arm = np.array([any(k in j for k in ARM_JOINTS) for j in body.joint_names])[dominant]
    return np.asarray((arm[model.indices] * model.weights).sum(axis=1) > 0.5)


def source_of(spec: str) -> str:
    """The BVH file a library entry is a window of (two windows of one file are one clip)."""
    return str(_parse_window(spec)[0].resolve())


def folds(library: Mapping[str, str], held_out: Sequence[str]
          ) -> list[tuple[str, list[str]]]:
    """(held-out clip, training clips) of the leave-one-clip-out: every library entry except
    the windows of the held-out clip's own file."""
    return [(held, [n for n, spec in library.items()
                    if source_of(spec) != source_of(library[held])]) for held in held_out]


@dataclass
class Garment:
    """One garment of the benchmark and its simulations, by clip."""

    label: str
    binding: GarmentBinding
    describe: dict[str, Any]
    pin: PinMode = "waistband"
    #: The topology the binding refers to (``anny-full`` for MakeHuman), None: the body.
    garment_body: AnnyBody | None = None
    sequences: dict[str, ClothSequence] = field(default_factory=dict)
    exploded: dict[str, str] = field(default_factory=dict)


def make_garments(body: AnnyBody, names: Sequence[str]) -> list[Garment]:
    """The garments as ``clothlayer simulate`` builds them."""
    rest = body.rest_vertices({})
    out = []
    for name in names:
        if name.startswith("makehuman:"):
            path = _makehuman_path(name.removeprefix("makehuman:"))
            full = load_body_model("anny:anny-full")
            binding = clear_of_body(load_mhclo(path), full.rest_vertices({}), rest, body.faces)
            out.append(Garment(path.stem, binding, {"makehuman": path.stem}, "tops", full))
        else:
            binding = sized_garment(name, body, rest, DEFAULT_SIZES[name], n_rings=RINGS,
                                    n_around=AROUND)
            out.append(Garment(name, binding, {**DEFAULT_SIZES[name], "rings": RINGS,
                                               "around": AROUND}))
    return out


def simulate_library(s: Setup, garment: Garment, motions: Mapping[str, tuple[Any, Any]],
                     library: Mapping[str, str]) -> None:
    """Simulate (or reuse) the garment under every clip; an exploding one is recorded."""
    case = SimulationCase(garment.label, garment.binding, MATERIAL_PRESETS["cotton"])
    for clip, (pose, translation) in motions.items():
        try:
            sim = s.simulate(f"{garment.label}/{clip}", [case], pose=pose,
                             translation=translation, parameters=(),
                             describe={"motion": {"bvh": library[clip], "frames": len(pose)},
                                       "garments": {garment.label: garment.describe}},
                             pin=garment.pin, garment_body=garment.garment_body)
        except SimulationExploded as exc:
            log(f"{garment.label}/{clip}: exploded: {exc}")
            garment.exploded[clip] = str(exc)
            continue
        q = sim.dataset.sequences[0]
        garment.sequences[clip] = ClothSequence(clip, q.clothing, q.body, q.parameters)


@dataclass(frozen=True)
class Fold:
    """One held-out clip of one garment: errors (mm) of the model and each baseline."""

    garment: str
    held: str
    trained_on: list[str]
    model_mm: float
    baselines_mm: dict[str, float]
    nearest_clip: str
    quality: QualityReport
    truth_jitter_mm: float
    truth_speed: float
    worst_frame: int
    worst_frame_mm: float
    warnings: int
    e_train_mm: float
    iterations: int
    arm_vertices: int
    #: The fastest synthesized vertex between two frames (m/s): among the arm-tied garment
    #: vertices, and among the others.
    speed_arm: float
    speed_rest: float
    #: The best baseline's garment (for the render).
    baseline: FloatArray

    @property
    def best_baseline(self) -> tuple[str, float]:
        name = min(self.baselines_mm, key=self.baselines_mm.__getitem__)
        return name, self.baselines_mm[name]


def aligned(n_frames: int, source_frames: int) -> IntArray:
    """Frame ``k`` of a held-out clip takes frame ``k mod n`` of an ``n``-frame training clip
    (clips differ in length; a training clip shorter than the held-out one is cycled)."""
    return np.arange(n_frames) % source_frames


def run_fold(s: Setup, garment: Garment, held: str, train_names: Sequence[str]) -> Fold | None:
    """Train on ``train_names``' simulations, predict ``held``'s, measure every baseline."""
    seqs = garment.sequences
    if held not in seqs:
        return None
    assert held not in train_names
    train = Dataset(tuple(seqs[n] for n in train_names if n in seqs), name="library")
    truth_seq = seqs[held]
    truth = truth_seq.clothing.vertices
    pose, translation = truth_seq.body.pose, truth_seq.body.translation
    assert pose is not None and translation is not None
    model = s.train(f"{garment.label} without {held}", train, s.config())
    pred = s.synth(f"{garment.label} {held}", model, pose, translation)
    quality = s.results[-1][1].quality
    assert quality is not None
    body, rest = s.body, s.rest
    dst_t = body.joint_transforms({}, pose, translation)
    layer = model.offset_layer()
    carried_mm = {q.name: mean_vertex_error_mm(
        carried(layer, *_aligned_source(body, train, q.name, len(pose)), rest, dst_t, rest),
        truth) for q in train.sequences}
    near = min(carried_mm, key=carried_mm.__getitem__)
    if garment.garment_body is None:
        skin = skinned(body, garment.binding, {}, dst_t)
    else:
        gb = garment.garment_body
        skin = skinned(gb, garment.binding, {}, gb.joint_transforms({}, pose, translation))
    per_frame = vertex_errors_mm(pred, truth).mean(axis=1)
    worst = int(per_frame.argmax())
    static = quasi_static(model, dst_t, rest)
    near_garment = carried(layer, *_aligned_source(body, train, near, len(pose)), rest, dst_t,
                           rest)
    candidates = {BASELINES[0]: static, BASELINES[1]: near_garment, BASELINES[2]: skin}
    errors = {b: mean_vertex_error_mm(v, truth) for b, v in candidates.items()}
    best = min(errors, key=errors.__getitem__)
    arm = arm_associated(body, model)
    speeds = [max_vertex_speed(pred[:, m], FPS) if m.any() else 0.0 for m in (arm, ~arm)]
    return Fold(
        garment=garment.label, held=held, trained_on=[q.name for q in train.sequences],
        model_mm=mean_vertex_error_mm(pred, truth),
        baselines_mm=errors,
        nearest_clip=near, quality=quality, truth_jitter_mm=temporal_jitter_mm(truth),
        truth_speed=max_vertex_speed(truth, FPS), worst_frame=worst,
        worst_frame_mm=float(per_frame[worst]), warnings=int(s.timings[-1][2]),
        e_train_mm=float(model.manifest["metrics"]["E_train_mm"]),
        iterations=int(model.manifest["metrics"].get("regression_iterations", -1)),
        arm_vertices=int(arm.sum()), speed_arm=speeds[0], speed_rest=speeds[1],
        baseline=candidates[best])


def _aligned_source(body: AnnyBody, train: Dataset, name: str, n_frames: int
                    ) -> tuple[FloatArray, FloatArray]:
    """A training sequence's garment and transforms, frame-aligned to ``n_frames``."""
    q = next(q for q in train.sequences if q.name == name)
    assert q.body.pose is not None and q.body.translation is not None
    idx = aligned(n_frames, len(q.body.pose))
    return q.clothing.vertices[idx], body.joint_transforms({}, q.body.pose[idx],
                                                           q.body.translation[idx])


def render_worst(s: Setup, garment: Garment, fold: Fold) -> str:
    """The garment's worst held-out frame: simulation, model and the clip's best baseline."""
    truth_seq = garment.sequences[fold.held]
    pose, translation = truth_seq.body.pose, truth_seq.body.translation
    assert pose is not None and translation is not None
    pred = next(r for label, r in reversed(s.results)
                if label == f"{garment.label} {fold.held}").clothing.vertices
    return s.render(f"worst_{garment.label}", f"{garment.label}, held-out {fold.held}: the "
                    f"model's worst frame ({fold.worst_frame_mm:.1f} mm)",
                    truth_seq.clothing.vertices, truth_seq.clothing.faces,
                    s.posed_body({}, pose, translation),
                    [("model", np.asarray(pred)), (fold.best_baseline[0], fold.baseline)],
                    frame=fold.worst_frame)


def motion_section(s: Setup, garments: Sequence[Garment], library: Mapping[str, str],
                   held_out: Sequence[str]) -> tuple[list[str], list[Fold]]:
    """The leave-one-clip-out tables, one per garment."""
    all_folds: list[Fold] = []
    lines = [
        "## Motion: leave one clip out",
        "",
        "Simulated: every garment under every clip of the library, cotton, neutral body. "
        "Library (window in the file's own time, resampled to "
        f"{FPS:g} fps, at most {s.frames} frames): "
        + "; ".join(f"`{n}` = `{Path(v).name}`" for n, v in library.items()) + ".",
        "",
        f"Trained, per held-out clip: one model on the simulations of every other clip of the "
        f"library (motion parameters only; {s.config().n_components} PCA components, MLP (60, "
        f"80), at most {s.max_iterations} L-BFGS iterations; extrapolation and collision "
        "resolution at their defaults). Baselines, against the same simulation: the "
        "quasi-static layer (the model's mean offsets on every frame), the offsets of the "
        "training clip that carries best onto the held-out motion (frame k of the held-out "
        "clip takes frame k mod n of an n-frame training clip; the best of all training clips, "
        "an oracle choice in the baseline's favour) and the garment skinned to the body.",
        "",
    ]
    for garment in garments:
        rows = []
        for held, train_names in folds(library, held_out):
            fold = run_fold(s, garment, held, train_names)
            if fold is not None:
                rows.append(fold)
        all_folds += rows
        lines += [f"### {garment.label}", ""]
        if garment.exploded:
            lines += ["Exploded in simulation (left out of training and testing): "
                      + "; ".join(f"{c}: {m}" for c, m in garment.exploded.items()) + ".", ""]
        if not rows:
            lines += ["No held-out clip could be measured.", ""]
            continue
        lines += [
            "| held out | model (mm) | " + " | ".join(f"{b} (mm)" for b in BASELINES)
            + " | model vs best baseline | E_train (mm) | L-BFGS iterations | garment vertices "
            "tied to the arms | fastest vertex: arm-tied / others (m/s) | range warnings |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for f in rows:
            _, best = f.best_baseline
            lines.append(
                f"| {f.held} | {f.model_mm:.2f} | {f.baselines_mm[BASELINES[0]]:.2f} | "
                f"{f.baselines_mm[BASELINES[1]]:.2f} ({f.nearest_clip}) | "
                f"{f.baselines_mm[BASELINES[2]]:.2f} | {100 * (f.model_mm / best - 1):+.0f} % | "
                f"{f.e_train_mm:.2f} | {f.iterations} | {f.arm_vertices} | "
                f"{f.speed_arm:.2f} / {f.speed_rest:.2f} | {f.warnings} |")
        means = {b: float(np.mean([f.baselines_mm[b] for f in rows])) for b in BASELINES}
        model_mean = float(np.mean([f.model_mm for f in rows]))
        lines += [
            f"| **mean over {len(rows)} clips** | {model_mean:.2f} | "
            + " | ".join(f"{means[b]:.2f}" for b in BASELINES) + " | "
            f"{100 * (model_mean / min(means.values()) - 1):+.0f} % | | | | | |",
            "",
        ]
        worst = max(rows, key=lambda f: f.model_mm)
        lines += [render_worst(s, garment, worst), ""]
    lines += arm_lines(all_folds)
    return lines, all_folds


def arm_lines(folds_: Sequence[Fold]) -> list[str]:
    """What the arm-tied garment vertices do, over every fold."""
    if not folds_:
        return []
    by_garment: dict[str, list[Fold]] = {}
    for f in folds_:
        by_garment.setdefault(f.garment, []).append(f)
    training = max(f.quality.training_max_vertex_speed or 0.0 for f in folds_)
    parts = []
    for g, rows in by_garment.items():
        tied = [f.arm_vertices for f in rows]
        faster = sum(f.speed_arm > f.speed_rest for f in rows)
        parts.append(f"{g}: {min(tied)}-{max(tied)} vertices per model, the fastest "
                     f"synthesized vertex among them in {faster} of {len(rows)} held-out clips "
                     f"(up to {max(f.speed_arm for f in rows):.1f} m/s; the other vertices up "
                     f"to {max(f.speed_rest for f in rows):.1f} m/s)")
    return [
        "Garment vertices tied to the arms (more than half their association weight on body "
        "vertices of the arms; the association is made on several training frames and each "
        "garment vertex keeps the one whose offsets vary least over the training data, "
        "`TrainingConfig.association_frames`; a suit's sleeves belong to the arms, a skirt's "
        "or a dress's vertices do not): " + "; ".join(parts) + ". The fastest vertex of any "
        f"training simulation: {training:.1f} m/s.",
        "",
    ]


def quality_lines(s: Setup, folds_: Sequence[Fold]) -> list[str]:
    """The quality report of every synthesized result."""
    truth = {f"{f.garment} {f.held}": f for f in folds_}
    lines = [
        "| synthesis | verdict | deepest inside (mm) | > 2 mm inside (%) | stretch max | "
        "jitter: synthesis / training / held-out simulation (mm/frame²) | fastest vertex: "
        "synthesis / training / held-out simulation (m/s) | frames with inputs out of range "
        "(most often) | other reasons |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, result in s.results:
        q = result.quality
        if q is None:
            continue
        f = truth.get(label)
        sim_j = f"{f.truth_jitter_mm:.2f}" if f else "-"
        sim_v = f"{f.truth_speed:.2f}" if f else "-"
        lines.append(
            f"| {label} | {q.verdict} | {q.penetration_max_mm:.2f} | "
            f"{100 * q.penetration_share:.2f} | {q.stretch_max:.2f} | {q.jitter_mm:.2f} / "
            f"{_num(q.training_jitter_mm)} / {sim_j} | {q.max_vertex_speed:.2f} / "
            f"{_num(q.training_max_vertex_speed)} / {sim_v} | "
            f"{_out_of_range(q)} | "
            f"{'; '.join(r for r in q.reasons if not r.startswith('inputs outside')) or '-'} |")
    return lines


def _out_of_range(q: QualityReport, most: int = 3) -> str:
    """Share of frames with any input out of range, and the columns that were most often."""
    top = sorted(q.inputs_out_of_range.items(), key=lambda kv: -kv[1])[:most]
    more = len(q.inputs_out_of_range) - len(top)
    return (f"{100 * q.frames_out_of_range:.0f} %"
            + (" (" + ", ".join(f"{c} {100 * v:.0f} %" for c, v in top)
               + (f", {more} more columns" if more else "") + ")" if top else ""))


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _met(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


def target_lines(s: Setup, folds_: Sequence[Fold]) -> list[str]:
    """Issue 20's targets, each with the figures and whether it is met."""
    lines = ["| target | measured | |", "|---|---|---|"]
    by_garment: dict[str, list[Fold]] = {}
    for f in folds_:
        by_garment.setdefault(f.garment, []).append(f)
    wins = [f for f in folds_ if f.model_mm < f.best_baseline[1]]
    losses = [f"{f.garment}/{f.held} ({f.model_mm:.1f} vs {f.best_baseline[0]} "
              f"{f.best_baseline[1]:.1f} mm)" for f in folds_ if f not in wins]
    lines.append(
        f"| on every held-out clip the model beats every baseline | {len(wins)} of "
        f"{len(folds_)} (garment, clip) pairs"
        + (f"; loses on {', '.join(losses)}" if losses else "") + f" | "
        f"{_met(bool(folds_) and not losses)} |")
    margins = []
    for g, rows in by_garment.items():
        best = min(float(np.mean([f.baselines_mm[b] for f in rows])) for b in BASELINES)
        model = float(np.mean([f.model_mm for f in rows]))
        margins.append((g, model, best, 1 - model / best))
    lines.append(
        f"| mean over clips at least {100 * MEAN_MARGIN:.0f} % below the best baseline "
        "(per garment: the model's mean against the lowest of the baselines' means) | "
        + "; ".join(f"{g}: {m:.1f} vs {b:.1f} mm ("
                    + (f"{100 * r:.0f} % below" if r >= 0 else f"{-100 * r:.0f} % above") + ")"
                    for g, m, b, r in margins)
        + f" | {_met(bool(margins) and all(r >= MEAN_MARGIN for *_, r in margins))} |")
    quality = [(label, r.quality) for label, r in s.results if r.quality is not None]
    deepest = max(quality, key=lambda x: x[1].penetration_max_mm)
    lines.append(
        f"| no synthesized vertex more than {POOR_PENETRATION_MM:g} mm inside the body | "
        f"deepest {deepest[1].penetration_max_mm:.2f} mm ({deepest[0]}), over "
        f"{len(quality)} syntheses | "
        f"{_met(deepest[1].penetration_max_mm <= POOR_PENETRATION_MM)} |")
    jittery = [f"{f.garment}/{f.held} ({f.quality.jitter_mm:.2f} vs {f.truth_jitter_mm:.2f})"
               for f in folds_ if f.quality.jitter_mm > f.truth_jitter_mm]
    lines.append(
        "| jitter at most the simulation's (each held-out clip's own simulation) | "
        f"{len(folds_) - len(jittery)} of {len(folds_)} at or below"
        + (f"; above: {', '.join(jittery)}" if jittery else "")
        + f" | {_met(bool(folds_) and not jittery)} |")
    fast = [f for f in folds_ if f.quality.training_max_vertex_speed is None
            or f.quality.max_vertex_speed > f.quality.training_max_vertex_speed]
    ratio = max((f.quality.max_vertex_speed / f.quality.training_max_vertex_speed
                 for f in folds_ if f.quality.training_max_vertex_speed), default=0.0)
    lines.append(
        "| no synthesized vertex moves more between two frames than the fastest simulated "
        "vertex of the training data | "
        f"{len(folds_) - len(fast)} of {len(folds_)} held-out clips within; the largest "
        f"ratio {ratio:.2f}"
        + (f"; over: {', '.join(f'{f.garment}/{f.held}' for f in fast)}" if fast else "")
        + f" | {_met(bool(folds_) and not fast)} |")
    shape = s.findings.get("shape")
    if shape:
        model = shape[0][1]
        carried_row = next(e for label, e in shape if "carried" in label)
        nearest_row = min(e for label, e in shape if "nearest" in label)
        lines.append(
            f"| held-out body shape: the model beats carried offsets and the nearest "
            f"training sequence | model {model:.2f}, carried {carried_row:.2f}, nearest "
            f"{nearest_row:.2f} mm | {_met(model < carried_row and model < nearest_row)} |")
    material = s.findings.get("material")
    if material:
        ok = all(e < ne for _, e, ne, _ in material)
        lines.append(
            "| held-out material: the model beats the nearest training sequence (on one "
            "body and motion the carried offsets are the nearest sequence itself) | "
            + "; ".join(f"{n}: model {e:.2f}, nearest {ne:.2f} mm" for n, e, ne, _ in material)
            + f" | {_met(ok)} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="14 frames, 3 clips, short preroll, few MLP iterations; writes under "
                         "/tmp")
    ap.add_argument("--out", type=Path, default=None, help="markdown file to write")
    args = ap.parse_args(argv)
    started = time.perf_counter()
    out_md = args.out or (Path("/tmp/clothlayer_generalization_quick/generalization.md")
                          if args.quick else REPO / "docs" / "results" / "generalization.md")
    body = load_body_model(f"anny:{TOPOLOGY}")
    frames = 14 if args.quick else 90
    s = Setup(body=body, rest=body.rest_vertices({}), frames=frames,
              sim={"substeps": 10, "iterations": 5, "preroll_frames": 6 if args.quick else 20},
              max_iterations=150 if args.quick else 800, out_md=out_md,
              render_dir=out_md.parent / out_md.stem)
    library = {n: LIBRARY[n] for n in QUICK_LIBRARY} if args.quick else dict(LIBRARY)
    held_out = QUICK_HELD_OUT if args.quick else HELD_OUT
    motions = {}
    for name, spec in library.items():
        pose, translation = library_motion(body, spec)
        motions[name] = (pose[:frames], translation[:frames])
    garments = make_garments(body, GARMENTS)
    for garment in garments:
        simulate_library(s, garment, motions, library)
    log("motion section")
    motion_lines, all_folds = motion_section(s, garments, library, held_out)

    pose, translation = motions[SHAPE_MATERIAL_CLIP if SHAPE_MATERIAL_CLIP in motions
                                else held_out[0]]
    clip = SHAPE_MATERIAL_CLIP if SHAPE_MATERIAL_CLIP in motions else held_out[0]
    drive = Drive(pose, translation, {"bvh": library[clip], "frames": len(pose)},
                  f"mocap window {clip} ({len(pose)} frames)")
    extra: list[str] = []
    for name, section in (("shape", lambda: section_shape(s, drive)),
                          ("material", lambda: section_material(
                              s, drive, HELD_MATERIALS[:1] if args.quick else HELD_MATERIALS,
                              sample=False))):
        log(f"{name} section")
        try:
            extra += section()
        except SimulationExploded as exc:
            extra += [f"## {name}", "", f"Not measured: a simulation exploded ({exc}).", ""]

    n_sets = len(s.simulated)
    n_reused = sum(p.reused for p in s.simulated)
    n_seq = sum(len(p.reports) for p in s.simulated)
    sim_rate = [r["seconds_per_frame"] for p in s.simulated for r in p.reports.values()]
    sim_frames = sum(len(p.dataset.sequences[0].clothing.vertices) for p in s.simulated)
    total = time.perf_counter() - started
    synth_ms = [ms for _, ms, _ in s.timings]
    lines = [
        "# Generalization: synthesis on motions, a body and a material it was not trained on",
        "",
        f"Generated by `bench/generalization_report.py`{' --quick' if args.quick else ''} on "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} in {total / 60:.1f} min "
        f"({n_reused} of {n_sets} simulated datasets reused from the cache `{cache_root()}`). "
        + ("**Quick mode: few frames, a short preroll and few training iterations; not the "
           "benchmark's figures.** " if args.quick else "")
        + f"Body: Anny `{TOPOLOGY}` ({body.n_vertices:,} vertices), neutral shape except in "
        f"the body-shape section. Simulated: {n_seq} sequences, {sim_frames} recorded frames "
        f"(and {sum(len(g.exploded) for g in garments)} that exploded, listed below) "
        f"at {FPS:g} fps after a {s.sim['preroll_frames']}-frame settling preroll each, newton "
        f"SolverVBD on the CPU, {s.sim['substeps']} substeps x {s.sim['iterations']} "
        f"iterations, {np.median(sim_rate):.3f} s per frame (median). Garments: "
        + ", ".join(f"{g.label} ({g.binding.n_vertices} vertices"
                    + (", bound to anny-full, pinned at the top of each piece)"
                       if g.garment_body is not None else ", pinned at its top band)")
                    for g in garments)
        + f". Synthesis: {np.median(synth_ms):.1f} ms per frame (median of "
        f"{len(synth_ms)}). Every error is the mean vertex error (mm) over all frames and "
        "vertices against the simulation of the same case; renders are coloured by "
        "per-vertex error, blue 0 mm to red >= 50 mm, body in grey.",
        "",
        "## Targets (issue 20)",
        "",
        *target_lines(s, all_folds),
        "",
        *motion_lines,
        *extra,
        "## Quality report of every synthesized result",
        "",
        "From `clothlayer.synthesis.quality` (the held-out simulation's own jitter and "
        "fastest vertex beside it for the held-out clips).",
        "",
        *quality_lines(s, all_folds),
        "",
        "## Simulation quality",
        "",
        *sim_quality_lines(s.simulated),
        "",
    ]
    s.write(lines, total)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
