"""One command for the paper's simulated applications: writes ``docs/results/simulated.md``.

- Material (§5.2): the 8 material presets of one skirt on one body and walk; material vectors
  (log10 of every solver parameter) reduced to 4 by PCA; train on 7 with Gaussian noise on the
  material parameters, predict the 8th, compare with its simulation and with the nearest
  training sequence. Repeated with every preset held out in turn.
- Fit (§5.3): one skirt in 5 sizes (length and hem width as ratios to body measurements),
  train on 4, predict the middle one.

Small on purpose (1,229-vertex Anny, a 384-vertex skirt, 36 frames) so it runs in a few
minutes on a laptop core. Run: ``.venv/bin/python bench/simulated_report.py``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from _common import REPO

from clothlayer.body import load_body_model
from clothlayer.metrics import mean_vertex_error_mm
from clothlayer.motion import WalkParameters, walk
from clothlayer.sequence import Dataset
from clothlayer.simulation import (
    MATERIAL_PRESETS,
    SimulationCase,
    simulate_dataset,
    sized_skirt,
    skirt_fit,
)
from clothlayer.synthesis import synthesize
from clothlayer.training import TrainingConfig, train_model

TOPOLOGY = "notoes_collapse10pc"
RINGS, AROUND, FRAMES, FPS = 12, 32, 36, 30.0
SIM = {"substeps": 10, "iterations": 5, "preroll_frames": 20}
NOISE = {"parameter_noise": 0.5, "noise_copies": 8}


def held_out(sim_dataset: Dataset, held: str, config: TrainingConfig, pose: np.ndarray,
             translation: np.ndarray) -> tuple[float, float, float]:
    """(prediction error, nearest training sequence's error, E_train), mm."""
    train = Dataset(tuple(s for s in sim_dataset.sequences if s.name != held))
    truth = next(s for s in sim_dataset.sequences if s.name == held)
    model = train_model(train, config)
    pred = synthesize(model, pose=pose, translation=translation, fps=FPS,
                      parameters=truth.parameters).clothing.vertices
    nearest = min(mean_vertex_error_mm(s.clothing.vertices, truth.clothing.vertices)
                  for s in train.sequences)
    return (mean_vertex_error_mm(pred, truth.clothing.vertices), nearest,
            float(model.manifest["metrics"]["E_train_mm"]))


def main() -> None:
    started = time.perf_counter()
    body = load_body_model(f"anny:{TOPOLOGY}")
    rest = body.rest_vertices({})
    pose, translation = walk(body.joint_names, FRAMES, FPS, WalkParameters(speed=0.7))
    skirt = sized_skirt(body, rest, length=0.45, width=1.6, n_rings=RINGS, n_around=AROUND)

    cases = [SimulationCase(name, skirt, m) for name, m in MATERIAL_PRESETS.items()]
    mats = simulate_dataset(body, cases, pose=pose, translation=translation, fps=FPS,
                            parameters=("material",), **SIM)
    config = TrainingConfig(n_components=40, test_fraction=0.0,
                            reduce_parameters={"material": 4}, max_iterations=800, **NOISE)
    material_rows = []
    for name in MATERIAL_PRESETS:
        err, nearest, e_train = held_out(mats.dataset, name, config, pose, translation)
        material_rows.append((name, err, nearest, e_train))

    # sample new materials in the reduced space and synthesize them (§5.2, Fig. 8)
    model = train_model(mats.dataset, config)
    mean, comps = model.parameter_reduction["material"]
    rng = np.random.default_rng(0)
    coords = np.stack([comps @ (np.asarray(s.parameters["material"]) - mean)
                       for s in mats.dataset.sequences])
    samples = rng.uniform(coords.min(0), coords.max(0), size=(3, len(comps)))
    sampled = []
    for c in samples:
        vec = mean + comps.T @ c
        out = synthesize(model, pose=pose, translation=translation, fps=FPS,
                         parameters={"material": vec.tolist()})
        nearest = min(mean_vertex_error_mm(s.clothing.vertices, out.clothing.vertices)
                      for s in mats.dataset.sequences)
        sampled.append((np.round(c, 2).tolist(), nearest, len(out.warnings)))

    sizes = [(0.35, 1.4), (0.40, 1.6), (0.45, 1.8), (0.50, 2.0), (0.55, 2.2)]
    size_cases = []
    for i, (length, width) in enumerate(sizes):
        g = sized_skirt(body, rest, length=length, width=width, n_rings=RINGS, n_around=AROUND)
        size_cases.append(SimulationCase(f"size_{i}", g, MATERIAL_PRESETS["cotton"],
                                         fit=skirt_fit(g, body, rest, AROUND)))
    fits = simulate_dataset(body, size_cases, pose=pose, translation=translation, fps=FPS,
                            parameters=("fit",), **SIM)
    fit_config = TrainingConfig(n_components=40, test_fraction=0.0, max_iterations=800, **NOISE)
    fit_rows = [(f"size_{i}", *held_out(fits.dataset, f"size_{i}", fit_config, pose,
                                         translation)) for i in (1, 2, 3)]

    reports = {**mats.reports, **fits.reports}
    lines = [
        "# Simulated data: material and fit applications (paper §5.2, §5.3)",
        "",
        f"Generated by `bench/simulated_report.py` in {time.perf_counter() - started:.0f} s. "
        f"Body: Anny `{TOPOLOGY}` (1,229 vertices), neutral shape, procedural walk at 0.7 m/s, "
        f"{FRAMES} frames at {FPS:g} fps after a {SIM['preroll_frames']}-frame settling "
        f"preroll. Garment: A-line skirt, {RINGS * AROUND} vertices. Solver: newton 1.8.0 "
        f"SolverVBD on the CPU, {SIM['substeps']} substeps x {SIM['iterations']} iterations.",
        "",
        "## Simulation quality",
        "",
        "| sequence | s/frame | max penetration (mm) | inside (mean %) | stretch mean | "
        "stretch max |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in reports.items():
        lines.append(f"| {name} | {r['seconds_per_frame']:.3f} | {r['penetration_mm_max']:.2f} | "
                     f"{100 * r['inside_fraction_mean']:.2f} | {r['stretch_mean']:.4f} | "
                     f"{r['stretch_max']:.3f} |")
    lines += [
        "",
        "## Material (§5.2): train on 7 presets, predict the 8th",
        "",
        "Material vector: log10 of the 8 solver parameters, reduced to 4 by PCA; Gaussian "
        f"noise {NOISE['parameter_noise']} (in units of the spread) on the material inputs, "
        f"{NOISE['noise_copies']} noisy copies. Errors are mean vertex errors over all frames "
        "against the held-out simulation.",
        "",
        "| held out | predicted (mm) | nearest training sequence (mm) | E_train (mm) |",
        "|---|---|---|---|",
    ]
    for name, err, nearest, e_train in material_rows:
        lines.append(f"| {name} | {err:.2f} | {nearest:.2f} | {e_train:.2f} |")
    wins = sum(err < nearest for _, err, nearest, _ in material_rows)
    lines += [
        "",
        f"The prediction beats the nearest training sequence for {wins} of "
        f"{len(material_rows)} held-out presets. The end members (the lightest and the "
        "stiffest) are extrapolations.",
        "",
        "New materials sampled uniformly in the box of the 4-D reduced space and synthesized "
        "(distance to the closest simulated sequence, and the number of range warnings):",
        "",
        "| reduced coordinates | closest simulated sequence (mm) | warnings |",
        "|---|---|---|",
    ]
    for c, nearest, n_warn in sampled:
        lines.append(f"| {c} | {nearest:.2f} | {n_warn} |")
    lines += [
        "",
        "## Fit (§5.3): one skirt in 5 sizes, train on 4, predict the held-out one",
        "",
        "Sizes are measured ratios: skirt length / waist-to-floor distance, hem circumference "
        "/ hip girth.",
        "",
        "| held out | fit (length, width) | predicted (mm) | nearest training (mm) | "
        "E_train (mm) |",
        "|---|---|---|---|---|",
    ]
    for name, err, nearest, e_train in fit_rows:
        fit = fits.reports[name]["fit"]
        lines.append(f"| {name} | {fit['length']:.3f}, {fit['width']:.3f} | {err:.2f} | "
                     f"{nearest:.2f} | {e_train:.2f} |")
    out = REPO / "docs" / "results" / "simulated.md"
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
