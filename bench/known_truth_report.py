"""Known-truth evaluation of the body fit under clothing -> ``docs/results/known_truth.md``.

Run as ``.venv/bin/python bench/known_truth_report.py [--quick] [--out docs/results]``.

Clothed sequences whose body is known go through the same estimation as the crane capture
(:func:`clothlayer.estimation.estimate_body` with its default options: the protocol the
service's ingest job and the crane report run):

1. sequences: the four MakeHuman garments (bound to Anny's ``anny-full`` topology) driven by
   each CMU clip in ``data/motion/cmu`` (a window of the clip, subsampled to 30 fps), and the
   procedural skirt (wide) and shirt (tight) under a CMU clip and under the procedural walk;
   every garment with the generated motion-dependent deformation
   (:func:`clothlayer.synthetic.garment_dynamics`);
2. the captured-looking surface: garment plus the uncovered skin of the true body
   (:func:`clothlayer.known_truth.dressed_capture`);
3. the estimate is scored against the true body: mean vertex error, joint position error,
   the share of body vertices outside the clothing, time per frame; tight garments against
   the 20 mm target, wide ones against the 35 mm one (issue 4);
4. diagnostics, all measured: error per body region (dominant skinning bone), error on the
   first frame (initialisation) against the rest, the frame-0 objective at the truth against
   at the estimate, the truth's joint-limit violations, and the facing found at
   initialisation against the true one. (The report's first run found every sequence fitted
   facing backwards: the facing candidates were the negated yaw. Fixed in
   ``estimation.facing_candidates``; the git history holds that run.)

Beside these open-hemmed captures, **capture-like** sequences (garment names ``hull:<garment>``,
``--cases capture-like`` runs them alone): the surface a multi-view stage records
(:func:`clothlayer.known_truth.capture_like`: the visual hull of one frame's body and garment, one
watertight template closed at a skirt's hem, carried over the frames), with the procedural
skirt and dress (wide), a tight MakeHuman garment and the simulator's dress, under CMU clips
of both rigs (``data/motion/cmu``, and the Character Creator clips in ``data/motion/cmu-cc``:
a dance, a jump, a walk).

Per-sequence results are cached (JSON, outside the repository) so the report stage can be
re-run; ``--no-cache`` recomputes.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import re
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ESTIMATION_SOURCES, REPO, SHARED, option_setting, source_digest

from clothlayer.estimation import FITTED_BONES
from clothlayer.typed import FloatArray

GARMENT_DIR = SHARED / "data/garments/makehuman"
CLIP_DIR = SHARED / "data/motion/cmu"
#: CMU clips on Reallusion Character Creator's rig (60 fps).
CC_CLIP_DIR = SHARED / "data/motion/cmu-cc"
#: Prefix of a capture-like case's garment name (``hull:skirt``).
HULL = "hull:"
#: Capture-like cases: garment -> motions (CMU clips of either rig). The procedural skirt and
#: dress (wide) under every motion; a tight MakeHuman suit with a skirt (female_elegantsuit01)
#: and the simulator's dress (``sim-dress``) under one clip of each rig.
CAPTURE_CLIPS = ("scaled_131_01", "scaled_131_02", "005_02", "002_04", "002_01")
CAPTURE_CASES: dict[str, tuple[str, ...]] = {
    "skirt": CAPTURE_CLIPS, "dress": CAPTURE_CLIPS,
    "female_elegantsuit01": ("scaled_131_01", "005_02"),
    "sim-dress": ("scaled_131_01", "005_02")}
#: Issue 4 targets, mean body vertex error (mm), per category.
TARGET_MM = {"tight": 20.0, "wide": 35.0}
#: A garment whose rest-pose vertices lie on average further than this from the body
#: surface counts as wide (the measure is printed per garment).
WIDE_MEAN_MM = 30.0
#: Body regions by the dominant skinning bone of a vertex (first match wins).
REGIONS = (("head", r"^(neck|head|eye)"), ("hands", r"^(wrist|finger|metacarpal)"),
           ("arms", r"^(clavicle|shoulder|upperarm|lowerarm)"), ("feet", r"^(foot|toe)"),
           ("legs", r"^(upperleg|lowerleg)"), ("torso", r""))


def log(line: str) -> None:
    """Print a timestamped progress line."""
    print(f"[{time.strftime('%H:%M:%S')}] {line}", flush=True)


def regions(body: Any) -> dict[str, Any]:
    """Vertex masks ``(V,)`` bool per region, by each vertex's dominant skinning bone."""
    dominant = body.dominant_joints()
    names = np.asarray(body.joint_names)[dominant]
    label = np.full(len(names), "", dtype=object)
    for region, pattern in REGIONS:
        free = label == ""
        hit = np.array([re.match(pattern, n) is not None for n in names[free]], dtype=bool)
        label[np.flatnonzero(free)[hit]] = region
    return {r: label == r for r, _ in REGIONS}


def garment_measure(binding: Any, garment_body: Any, body: Any) -> dict[str, float]:
    """Distance of the rest-pose garment to the estimation body's rest surface, mm."""
    import trimesh

    g = binding.rest_vertices(garment_body.rest_vertices({}))
    surface = trimesh.Trimesh(body.rest_vertices({}), body.faces, process=False)
    _, dist, _ = trimesh.proximity.closest_point(surface, g)
    return {"mean_mm": float(dist.mean() * 1000), "p95_mm": float(np.percentile(dist, 95) * 1000),
            "max_mm": float(dist.max() * 1000), "vertices": int(binding.n_vertices)}


def facing_deg(root_rotvec: FloatArray) -> float:
    """Yaw (degrees about Z) of the body's facing, from a root rotation vector ``(3,)``."""
    from scipy.spatial.transform import Rotation

    f = Rotation.from_rotvec(root_rotvec).apply([0.0, -1.0, 0.0])  # Anny faces -Y at rest
    return float(np.degrees(np.arctan2(f[0], -f[1])))


def limit_violations(body: Any, pose: FloatArray) -> dict[str, float]:
    """Largest excess (rad) of the truth's rotation vectors over ``JOINT_LIMITS``, per bone."""
    from clothlayer.estimation import JOINT_LIMITS

    out = {}
    for bone, (low, high) in JOINT_LIMITS.items():
        if bone not in body.joint_names:
            continue
        p = pose[:, body.joint_names.index(bone)]
        excess = np.maximum(p - np.asarray(high), 0) + np.maximum(np.asarray(low) - p, 0)
        if excess.max() > 0.01:
            out[bone] = float(excess.max())
    return out


def frame0_objective(body: Any, capture: Any, est: Any, options: Any) -> dict[str, float]:
    """The estimation objective on frame 0 at the truth (fitted bones only) and the estimate.

    Uses the estimation's own objective (read only): a lower value at the truth than at the
    estimate means the optimiser stopped in another basin, not that the objective is wrong.
    """
    import torch

    from clothlayer.estimation import vertex_normals
    from clothlayer.estimation.objective import WEIGHTS, _hand_weight, _Objective

    cloth = capture.clothing.vertices[:1]
    obj = _Objective(body, cloth, vertex_normals(cloth, capture.clothing.faces), options,
                     _hand_weight(body, options.hand_weight), capture.clothing.faces)
    out = {}
    for key, seq in (("truth", capture.truth), ("estimate", est.body)):
        vec = np.asarray(body.shape_vector(seq.shape), dtype=np.float64)
        logits = torch.from_numpy(np.log(np.clip(vec, 1e-6, 1 - 1e-6)
                                         / np.clip(1 - vec, 1e-6, 1)))
        with torch.no_grad():
            obj.nn_cache = None
            total, terms = obj(np.array([0]), torch.from_numpy(seq.pose[:1, obj.bones]),
                               torch.from_numpy(seq.translation[:1]), logits, obj.rest(logits))
        out[key] = float(total)
        out[f"{key}_limits"] = terms["limits"] * WEIGHTS["limits"]
    return out


def base_garment(garment: str) -> str:
    """The garment a case wears (``hull:sim-dress`` -> ``dress``)."""
    g = garment.removeprefix(HULL)
    return "dress" if g == "sim-dress" else g


def clip_path(clip: str) -> Path:
    """A CMU clip's BVH file, in ``data/motion/cmu`` or ``data/motion/cmu-cc``."""
    path = CLIP_DIR / f"{clip}.bvh"
    return path if path.exists() else CC_CLIP_DIR / f"{clip}.bvh"


def clip_step(fps: float, step: int) -> int:
    """The frame step giving ``--step``'s rate on a clip of ``fps`` (``--step`` is for 120 fps)."""
    return max(1, round(step * fps / 120.0))


def make_binding(garment: str, body: Any, full_body: Any) -> tuple[Any, Any]:
    """A garment's binding and the body topology it refers to."""
    from clothlayer.garments import load_mhclo, procedural_dress
    from clothlayer.synthetic import make_garment

    g = base_garment(garment)
    if g in ("skirt", "shirt"):
        return make_garment(body, g), body
    if g == "dress":
        return procedural_dress(body.rest_vertices({}), body.faces, body.joint_names,
                                body.skinning_weights), body
    return load_mhclo(GARMENT_DIR / g / f"{g}.mhclo"), full_body


def build_case(garment: str, clip: str, body: Any, full_body: Any, frames: int, step: int,
               start: int, cache: Path | None = None) -> tuple[Any, Any, Any]:
    """The generated sequence, its binding and the body the binding refers to.

    ``sim-dress`` is the procedural dress simulated by :func:`clothlayer.simulation.
    simulate_garment` over the same motion (pinned at its top band), cached under ``cache``.
    """
    from clothlayer.bvh import read_bvh
    from clothlayer.motion import WalkParameters
    from clothlayer.synthetic import generate_sequence

    binding, gbody = make_binding(garment, body, full_body)
    name = f"{garment}@{clip}"
    if clip == "walk":
        gen = generate_sequence(body, binding, name=name, n_frames=frames, fps=30.0,
                                motion=WalkParameters(), garment_body=gbody)
    else:
        motion = read_bvh(clip_path(clip), body=body)
        step = clip_step(motion.fps, step)
        sel = slice(start, start + step * frames, step)
        gen = generate_sequence(body, binding, name=name, fps=motion.fps / step,
                                pose=motion.pose[sel], translation=motion.translation[sel],
                                garment_body=gbody)
    seq = gen.sequence
    if garment.removeprefix(HULL) == "sim-dress":
        seq = dataclasses.replace(seq, clothing=simulated(seq, binding, body, cache))
    return seq, binding, gbody


def simulated(seq: Any, binding: Any, body: Any, cache: Path | None) -> Any:
    """The garment simulated over a sequence's motion (cached as ``.npz``, no pickle)."""
    from clothlayer.sequence import MeshSequence
    from clothlayer.simulation import simulate_garment

    truth = seq.body
    key = source_digest("clothlayer/simulation.py", "clothlayer/garments.py")
    h = hashlib.sha256(np.ascontiguousarray(truth.pose).tobytes()
                                     + np.ascontiguousarray(truth.translation).tobytes()
                                     + key.encode()).hexdigest()[:16]
    path = cache / f"sim-{h}.npz" if cache is not None else None
    if path is not None and path.exists():
        with np.load(path, allow_pickle=False) as data:
            vertices = np.asarray(data["vertices"])
    else:
        start = time.perf_counter()
        result = simulate_garment(body, binding, pose=truth.pose, translation=truth.translation,
                                  fps=seq.clothing.fps, pin="waistband", name=seq.name)
        vertices = result.clothing.vertices
        log(f"{seq.name}: simulated in {time.perf_counter() - start:.0f} s, deepest "
            f"{result.penetration_mm.max():.1f} mm inside the body")
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(path, vertices=vertices)
    return MeshSequence(vertices, seq.clothing.faces, fps=seq.clothing.fps, source=seq.name)


def surface_measures(capture: Any, body: Any) -> dict[str, Any]:
    """A capture-like surface in numbers: topology, truth inside, stretch over the frames."""
    from clothlayer.capture_surface import edge_stretch, folded_faces, surface_topology
    from clothlayer.estimation import winding_inside

    cloth = capture.clothing
    topo = surface_topology(cloth.vertices[0], cloth.faces)
    inside = np.stack([winding_inside(cloth.vertices[k], cloth.faces, capture.truth_vertices[k])
                       for k in range(cloth.n_frames)])
    hand = regions(body)["hands"]
    stretch = edge_stretch(cloth.vertices, cloth.faces)
    return {
        "vertices": int(cloth.n_vertices), "faces": int(len(cloth.faces)),
        "genus": int(topo["genus"]), "components": int(topo["components"]),
        "watertight": bool(topo["watertight"]),
        "inside_min": float(inside.mean(1).min()), "inside_mean": float(inside.mean()),
        "inside_nonhand_min": float(inside[:, ~hand].mean(1).min()),
        "inside_hand_min": float(inside[:, hand].mean(1).min()),
        "stretch_p99_worst": float(np.percentile(stretch, 99, axis=1).max()),
        "stretch_p1_worst": float(np.percentile(stretch, 1, axis=1).min()),
        "stretch_max": float(stretch.max()),
        "edges_over_2x": float((stretch.max(0) > 2.0).mean()),
        "folded_max": int(folded_faces(cloth.vertices, cloth.faces).max()),
        **{k: float(v) for k, v in capture.made.items()},
    }


def run_case(garment: str, clip: str, body: Any, full_body: Any, options: Any,
             args: argparse.Namespace, masks: dict[str, Any]) -> dict[str, Any]:
    """Generate, dress, estimate and score one sequence."""
    from clothlayer.estimation import estimate_body, facing_candidates
    from clothlayer.known_truth import (
        capture_like,
        dressed_capture,
        garment_bones,
        joint_positions,
        truth_outside,
    )

    seq, binding, gbody = build_case(garment, clip, body, full_body, args.frames, args.step,
                                     args.start, args.cache)
    surface: dict[str, Any] | None = None
    if garment.startswith(HULL):
        capture = capture_like(seq, body, template_frame=args.template_frame)
        raw_outside = None
        resolved_outside = truth_outside(capture)
        surface = surface_measures(capture, body)
        log(f"{seq.name}: {capture.clothing.n_frames} frames, capture-like surface of "
            f"{capture.clothing.n_vertices} vertices, genus {surface['genus']}, hull "
            f"{surface['hull_seconds']:.1f} s + carried {surface['carry_seconds']:.1f} s; truth "
            f"inside {100 * surface['inside_min']:.1f} % on the worst frame")
    else:
        covers = garment_bones(binding, gbody)
        capture = dressed_capture(seq, body, covers=covers)
        raw_outside = truth_outside(dressed_capture(seq, body, resolve=False, covers=covers))
        resolved_outside = truth_outside(capture)
        log(f"{seq.name}: {capture.clothing.n_frames} frames, {binding.n_vertices} garment + "
            f"{capture.clothing.n_vertices - binding.n_vertices} skin vertices")
    if args.surface_only:
        return {"garment": garment, "clip": clip, "surface": surface,
                "frames": int(capture.clothing.n_frames)}
    est = estimate_body(capture.clothing, body, options, progress=lambda s: log(f"  {s}"))
    truth = capture.truth
    assert truth.pose is not None and truth.translation is not None
    assert est.body.pose is not None and est.body.translation is not None
    err = np.linalg.norm(est.vertices - capture.truth_vertices, axis=-1) * 1000  # (T, V)
    jt = joint_positions(body, truth.shape, truth.pose, truth.translation)
    je = joint_positions(body, est.body.shape, est.body.pose, est.body.translation)
    jerr = np.linalg.norm(je - jt, axis=-1) * 1000  # (T, J)
    from clothlayer.estimation import FITTED_BONES
    from clothlayer.estimation.objective import WEIGHTS
    from clothlayer.estimation.start import INIT_YAW_OFFSETS

    fitted = [body.joint_names.index(b) for b in FITTED_BONES]
    candidates = np.degrees(facing_candidates(capture.clothing.vertices[0], INIT_YAW_OFFSETS))
    obj = frame0_objective(body, capture, est, options)
    return {
        "garment": garment, "clip": clip, "frames": int(capture.clothing.n_frames),
        "fps": float(seq.clothing.fps), "garment_vertices": int(binding.n_vertices),
        "skin_vertices": (0 if surface else
                          int(capture.clothing.n_vertices - binding.n_vertices)),
        "surface": surface,
        "vertex_mm": float(err.mean()), "vertex_mm_frame0": float(err[0].mean()),
        "vertex_mm_rest": float(err[1:].mean()) if len(err) > 1 else float("nan"),
        "vertex_mm_worst_frame": float(err.mean(1).max()),
        "vertex_mm_per_frame": [float(x) for x in err.mean(1)],
        "joint_mm": float(jerr.mean()), "joint_mm_fitted": float(jerr[:, fitted].mean()),
        "truth_outside_raw": (None if raw_outside is None else
                              [float(raw_outside.mean()), float(raw_outside.max())]),
        "truth_outside": [float(resolved_outside.mean()), float(resolved_outside.max())],
        "outside_mean": float(est.outside_fraction.mean()),
        "outside_worst": float(est.outside_fraction.max()),
        "seconds": float(est.seconds), "s_per_frame": float(est.seconds / len(err)),
        "regions_mm": {r: float(err[:, m].mean()) for r, m in masks.items() if m.any()},
        "yaw_truth": facing_deg(truth.pose[0, 0]),
        "yaw_candidates": [float(a) for a in candidates],
        "yaw_init": float(np.degrees(est.yaw)),
        "yaw_fitted": facing_deg(est.body.pose[0, 0]),
        "objective": obj, "limit_violations": limit_violations(body, truth.pose),
        "limits_weight": float(WEIGHTS["limits"]),
        "height_truth": float(np.ptp(capture.truth_vertices[0, :, 2])),
        "height_estimate": float(np.ptp(est.vertices[0, :, 2])),
        "shape": est.body.shape, "log": est.log,
        "frame0_stages_mm": {
            name: frame0_errors(v, capture.truth_vertices[0], masks)
            for name, v in {**est.frame0_stages, "final": est.vertices[0]}.items()},
        "stage_seconds": est.stage_seconds,
    }


def frame0_errors(vertices: FloatArray, truth: FloatArray,
                  masks: dict[str, Any]) -> dict[str, float]:
    """Mean vertex error (mm) of one frame's body, over all vertices, the hands and the arms."""
    err = np.linalg.norm(vertices - truth, axis=-1) * 1000
    return {"all": float(err.mean()), "hands": float(err[masks["hands"]].mean()),
            "arms": float(err[masks["arms"]].mean())}


def distance_from_rest(body: Any, clip: str, args: argparse.Namespace) -> dict[str, float]:
    """Mean vertex distance (mm) of a motion's poses from Anny's rest pose, root removed.

    The initialisation fits frame 0 starting from the rest pose: ``frame0`` is how far that
    start is, ``min`` the closest frame of the whole clip (every ``args.step``th frame).
    """
    from clothlayer.bvh import read_bvh
    from clothlayer.motion import WalkParameters, walk

    if clip == "walk":
        pose, _ = walk(body.joint_names, args.frames, 30.0, WalkParameters())
        pose = np.concatenate([pose[:1], pose])
    else:
        motion = read_bvh(clip_path(clip), body=body)
        step = clip_step(motion.fps, args.step)
        pose = motion.pose[::step]
        pose = np.concatenate([pose[args.start // step:][:1], pose])
    pose = pose.copy()
    pose[:, 0] = 0.0
    posed = body.posed_vertices({}, pose, np.zeros((len(pose), 3)))
    rest = body.posed_vertices({}, *body.zero_pose(1))
    d = np.linalg.norm(posed - rest, axis=-1).mean(1) * 1000
    return {"frame0": float(d[0]), "min": float(d.min())}


def yaw_check(body: Any) -> list[tuple[float, float, float]]:
    """The two unturned facing candidates for Anny's rest pose turned by a known yaw (deg)."""
    from clothlayer.estimation import facing_candidates

    out = []
    for deg in (0.0, 30.0, 60.0, 90.0, 150.0, -120.0):
        pose, trans = body.zero_pose(1)
        pose = pose.copy()
        pose[0, 0, 2] = np.radians(deg)
        a, b = np.degrees(facing_candidates(body.posed_vertices({}, pose, trans)[0]))
        out.append((deg, float(a), float(b)))
    return out


def _cases(quick: bool, which: str = "all") -> list[tuple[str, str]]:
    garments = sorted(p.parent.name for p in GARMENT_DIR.glob("*/*.mhclo"))
    clips = sorted(p.stem for p in CLIP_DIR.glob("*.bvh"))
    if quick:
        cases = [(garments[0], clips[0]), ("shirt", "walk")]
        hull = [(HULL + "skirt", clips[0])]
    else:
        cases = [(g, c) for c in clips for g in garments]  # every garment under one clip first
        cases += [(g, m) for g in ("skirt", "shirt") for m in (clips[0], "walk")]
        hull = [(HULL + g, c) for g, cs in CAPTURE_CASES.items() for c in cs
                if clip_path(c).exists()]
    return {"all": cases + hull, "open": cases, "capture-like": hull}[which]


def _fmt_pass(value: float, target: float) -> str:
    return "**pass**" if value < target else "**FAIL**"


def write_report(path: Path, results: list[dict[str, Any]], measures: dict[str, Any],
                 category: dict[str, str], args: argparse.Namespace, options: Any,
                 yaw_rows: list[tuple[float, float, float]], total_s: float,
                 body: Any, missing: list[str], rest_distance: dict[str, dict[str, float]]) -> None:
    """Write the markdown report from the measurements."""
    from clothlayer.estimation.objective import WEIGHTS

    est_opts = asdict(options)
    lines = [
        "# Known-truth evaluation of the body fit under clothing",
        "",
        f"Generated by `.venv/bin/python bench/known_truth_report.py"
        f"{' --quick' if args.quick else ''}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
        f"). Estimation time, measured when each sequence was computed: "
        f"{sum(r['seconds'] for r in results) / 60:.1f} min for {len(results)} sequences; "
        f"this invocation took {total_s / 60:.1f} min (per-sequence results are cached "
        "outside the repository and read back, not recomputed). The machine's 2 cores were "
        f"shared with other jobs (load average {os.getloadavg()[1]:.1f} over the last 5 min when "
        "written), so times per frame are several times an idle machine's. Every number "
        "below is measured by that command; the text around the tables is generated from them.",
        "",
        "## Set-up",
        "",
        f"- **Body model** for the truth and the estimate: `anny:{args.topology}` "
        f"({body.n_vertices} vertices), neutral shape. Chosen for time: the report was meant to "
        "run in about 20 minutes on one busy core, and the default `anny:anny` (13,718 "
        "vertices, 11x more) costs about 1-2 s per frame per fitting stage (FACTS); the table's "
        "*s / frame* is what the small topology cost here (whole estimation over frames), "
        f"{np.mean([r['s_per_frame'] for r in results]) if results else 0:.1f} s on average on "
        "the loaded machine, so the planned sequences did not fit in 20 minutes. Errors are "
        "measured "
        "on this topology's vertices. MakeHuman garments are evaluated on `anny:anny-full` "
        "(their binding's topology; same skeleton) and posed by the same motion.",
        f"- **Motion**: each CMU clip from raw frame {args.start}, every {args.step}th frame "
        f"({args.frames} frames); the procedural walk (`WalkParameters()`, {args.frames} frames "
        "at 30 fps). Garments carry the generated motion-dependent deformation "
        "(`garment_dynamics`, which works from any pose; MakeHuman garments have no free hem, "
        "so they get only the spine-bend wrinkles).",
        "- **Capture**: `dressed_capture` - the garment plus the true body pushed out 4 mm where "
        "the garment does not cover it (it works on a garment of another topology: the garment "
        "sequence is in world space). Garments are bound to the body by skinning, so a pose "
        "folds them through it; as real cloth rests on the actor, garment vertices inside the "
        "true body are pushed out to 4 mm first (`resolve_penetration`), and only skin inside "
        "the garment is hidden (a hand hanging beside the trousers stays in the capture; before "
        "this, any skin within 3 cm of the garment was removed, arms beside a top included), "
        "and only skin of the bones the garment is worn on (`garment_bones`: the bones that "
        "carry 10 % or more of the skinning weight of one of its vertices), so a hand beside "
        "a skirt lies on it rather than inside its bell, and a thumb against a jacket is seen "
        "(before this, the skirt under CMU clip 131_01 hid a hand on frame 0). "
        "*Truth inside the capture* below measures what is left.",
        "- **Capture-like** sequences (garment `hull:<garment>`; `sim-dress` is the procedural "
        "dress simulated by `simulation.simulate_garment`): `known_truth.capture_like` - the "
        "surface a multi-view stage records, one watertight template of about 10k vertices "
        "with one topology over all frames: the visual hull of one frame's body and garment "
        f"({'the open frame' if args.template_frame is None else f'frame {args.template_frame}'}"
        ", `--template-frame`) "
        "(16 cameras around the actor, at and above its middle, never below), closed at a "
        "skirt's hem (its inside holds both thighs) and fused wherever no view separates two "
        "parts (fingers, a hand on the hip), then carried to every frame on the body and the "
        "garment (`capture_surface.bind_template`). *Capture-like surfaces* below measures "
        "them. CMU clips of Character Creator's rig (`data/motion/cmu-cc`, 60 fps) are taken "
        "every `--step / 2`th frame, for the same 30 fps.",
        "- **Estimation**: `estimate_body` with its default options (the service's and the "
        "crane report's protocol): "
        + ", ".join(f"`{k}={v}`" for k, v in est_opts.items())
        + "; every other value is a constant of the estimation (`docs/estimation.md`), the "
        "objective's weights " + ", ".join(f"`{k}={v}`" for k, v in WEIGHTS.items()) + ".",
        f"- **Metrics**: vertex error = mean over frames and all {body.n_vertices} body vertices "
        "of the distance to the true body; joint error = mean over frames of the distance of "
        f"every bone head ({body.n_joints} joints, fingers and toes included; the column "
        f"*{len(FITTED_BONES)} fitted* is over the bones the estimation fits); outside = share "
        "of non-hand body vertices more than 5 mm outside the clothing (the estimate's own "
        "measure), mean and worst frame.",
        "",
        "## Garments: tight or wide",
        "",
        f"Measure: distance of the rest-pose garment vertices to the body surface. A garment is "
        f"**wide** when the mean exceeds {WIDE_MEAN_MM:.0f} mm, otherwise **tight**.",
        "",
        "| garment | vertices | mean mm | p95 mm | max mm | category | target |",
        "|---|---:|---:|---:|---:|---|---:|",
    ]
    for g, m in measures.items():
        lines.append(f"| {g} | {m['vertices']} | {m['mean_mm']:.1f} | {m['p95_mm']:.1f} | "
                     f"{m['max_mm']:.1f} | {category[g]} | < {TARGET_MM[category[g]]:.0f} mm |")
    lines += [
        "",
        "## Results per sequence",
        "",
        "| garment | motion | frames | category | vertex mm | joint mm (all) | joint mm "
        f"({len(FITTED_BONES)} fitted) | outside mean % | outside worst % | s / frame | target |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in results:
        c = category[r["garment"]]
        lines.append(
            f"| {r['garment']} | {r['clip']} | {r['frames']} | {c} | {r['vertex_mm']:.1f} | "
            f"{r['joint_mm']:.1f} | {r['joint_mm_fitted']:.1f} | {100 * r['outside_mean']:.2f} "
            f"| {100 * r['outside_worst']:.2f} | {r['s_per_frame']:.2f} | "
            f"{_fmt_pass(r['vertex_mm'], TARGET_MM[c])} (< {TARGET_MM[c]:.0f}) |")
    if missing:
        lines += ["", f"**Not run** ({len(missing)} of {len(missing) + len(results)} planned "
                  "sequences, for lack of time on the shared machine): " + ", ".join(missing)
                  + "."]
    lines += ["", "## Summary per category", ""]
    for c in ("tight", "wide"):
        rs = [r for r in results if category[r["garment"]] == c]
        if not rs:
            continue
        n_pass = sum(r["vertex_mm"] < TARGET_MM[c] for r in rs)
        v = np.array([r["vertex_mm"] for r in rs])
        j = np.array([r["joint_mm"] for r in rs])
        lines.append(f"- **{c}** (target < {TARGET_MM[c]:.0f} mm): {n_pass} of {len(rs)} "
                     f"sequences pass; vertex error mean {v.mean():.1f} mm (range "
                     f"{v.min():.1f}-{v.max():.1f}), joint error mean {j.mean():.1f} mm. "
                     f"{'Target met.' if n_pass == len(rs) else 'Target missed.'}")
        open_hem = [r for r in rs if not r["garment"].startswith(HULL)]
        for kind, sel in (("CMU clips", [r for r in open_hem if r["clip"] != "walk"]),
                          ("procedural walk", [r for r in open_hem if r["clip"] == "walk"]),
                          ("capture-like surfaces",
                           [r for r in rs if r["garment"].startswith(HULL)])):
            if sel:
                vv = np.array([r["vertex_mm"] for r in sel])
                lines.append(f"  - under {kind}: {sum(x < TARGET_MM[c] for x in vv)} of "
                             f"{len(sel)} pass, vertex error mean {vv.mean():.1f} mm")
    flipped = [r for r in results if abs(_wrap(r["yaw_fitted"] - r["yaw_truth"])) > 90]
    right = [r for r in results if r not in flipped]
    lines += ["", f"- **Facing**: {len(flipped)} of {len(results)} sequences were fitted facing "
              "more than 90 degrees away from the truth (see *Facing at initialisation*)"
              + (f"; their vertex error mean is "
                 f"{np.mean([r['vertex_mm'] for r in flipped]):.1f} mm" if flipped else "")
              + (f"; the {len(right)} fitted facing the right way: vertex error mean "
                 f"{np.mean([r['vertex_mm'] for r in right]):.1f} mm ("
                 + ", ".join(f"{r['garment']} / {r['clip']} {r['vertex_mm']:.1f}"
                             for r in right) + ")" if right else "") + "."]
    surfaced = [r for r in results if r.get("surface")]
    if surfaced:
        lines += ["", "## Capture-like surfaces", "",
                  "The capture-like surfaces in numbers: size and topology (frame 0's; every "
                  "frame has the same faces), the share of the true body inside the surface by "
                  "its winding number (worst frame; all vertices, non-hand, hands: fingers fuse "
                  "into a capture's blob hand), the edge stretch over the frames (length over "
                  "frame 0's; the membrane closing a hem stretches as the legs swing under it), "
                  "faces folded over a neighbour (> 120 degrees), and the seconds to build the "
                  "hull and to carry it over the frames.", "", *SURFACE_HEADER]
        for r in surfaced:
            sf = r["surface"]
            lines.append(
                f"| {r['garment']} | {r['clip']} | {r['frames']} | {sf['vertices']} | "
                f"{sf['faces']} | {sf['components']} | {sf['genus']} | "
                f"{'yes' if sf['watertight'] else 'no'} | {100 * sf['inside_min']:.1f} | "
                f"{100 * sf['inside_nonhand_min']:.1f} | {100 * sf['inside_hand_min']:.1f} | "
                f"{sf['stretch_p99_worst']:.2f} | {100 * sf['edges_over_2x']:.2f} | "
                f"{sf['stretch_max']:.1f} | {sf['folded_max']} | {sf['template_frame']:.0f} | "
                f"{sf['hull_seconds']:.1f} | "
                f"{sf['carry_seconds']:.1f} | - |")
    lines += _diagnosis(results, category, yaw_rows, rest_distance)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def _diagnosis(results: list[dict[str, Any]], category: dict[str, str],
               yaw_rows: list[tuple[float, float, float]],
               rest_distance: dict[str, dict[str, float]]) -> list[str]:
    """The diagnostic sections (regions, initialisation, objective, limits, facing)."""
    if not results:
        return []
    names = [r for r, _ in REGIONS]
    lines = [
        "",
        "## Diagnosis",
        "",
        "### Truth inside the capture",
        "",
        "Share of the true body's vertices more than 5 mm outside the capture's clothing, by the "
        "estimator's own measure (`known_truth.truth_outside`: nearest clothing vertex, its "
        "normal, the normal check, and never outside where the capture encloses it by its "
        "winding number, `estimation.winding_inside`), mean and worst frame: with the "
        "garment as its skinning "
        "binding poses it, and after `resolve_penetration` (what the estimation sees). The "
        "estimation's outside penalty is strong; wherever the truth itself is outside, the "
        "optimum moves away from the truth.",
        "",
        "| garment | motion | as bound: mean % | worst % | resolved: mean % | worst % |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in results:
        if "truth_outside" not in r:
            continue
        raw, res = r["truth_outside_raw"], r["truth_outside"]
        as_bound = (f"{100 * raw[0]:.2f} | {100 * raw[1]:.2f}" if raw is not None
                    else "- | -")  # a capture-like surface is built from the resolved garment
        lines.append(f"| {r['garment']} | {r['clip']} | {as_bound} "
                     f"| {100 * res[0]:.2f} | {100 * res[1]:.2f} |")
    lines += [
        "",
        "### Where the error is: body regions",
        "",
        "Mean vertex error (mm) per region (vertices by their dominant skinning bone), and the "
        "error of frame 0 (the initialisation) against the tracked frames after it.",
        "",
        "| garment | motion | " + " | ".join(names) + " | frame 0 | frames 1.. | worst frame |",
        "|---|---|" + "---:|" * (len(names) + 3),
    ]
    for r in results:
        reg = r["regions_mm"]
        lines.append(f"| {r['garment']} | {r['clip']} | "
                     + " | ".join(f"{reg[n]:.1f}" if n in reg else "-" for n in names)
                     + f" | {r['vertex_mm_frame0']:.1f} | {r['vertex_mm_rest']:.1f} | "
                     f"{r['vertex_mm_worst_frame']:.1f} |")
    worst = {n: max(results, key=lambda r: r["regions_mm"].get(n, 0.0)) for n in names}
    top = sorted(names, key=lambda n: -np.mean([r["regions_mm"].get(n, 0.0) for r in results]))
    lines += ["", "Averaged over the sequences the largest region errors are "
              + ", ".join(f"{n} {np.mean([r['regions_mm'].get(n, 0.0) for r in results]):.1f} mm"
                          for n in top[:3])
              + f" (the worst single value: {top[0]} {worst[top[0]]['regions_mm'][top[0]]:.1f} mm"
              f" on {worst[top[0]]['garment']} / {worst[top[0]]['clip']})."]
    moving = [r for r in results if r["frames"] > 1]
    if moving:
        f0 = float(np.mean([r["vertex_mm_frame0"] for r in moving]))
        later = float(np.mean([r["vertex_mm_rest"] for r in moving]))
        held = sum(r["vertex_mm_rest"] <= r["vertex_mm_frame0"] + 2.0 for r in moving)
        lines += ["", f"Frame 0 against the tracked frames, averaged over the sequences: "
                  f"{f0:.1f} mm / {later:.1f} mm; the tracked frames stay within 2 mm of "
                  f"frame 0 (or below it) on {held} of {len(moving)} sequences."]
    lines += [
        "",
        "### Optimiser or objective: frame 0",
        "",
        "The estimation's own objective on frame 0, evaluated at the true body (its pose on the "
        "fitted bones, true shape) and at the estimate; *limits* is the joint-limit term's share "
        "of it. When the truth scores lower, the fit stopped in another basin (the optimiser, "
        "not the objective, is at fault).",
        "",
        "| garment | motion | objective at truth | of which limits | objective at estimate "
        "| truth lower? | height truth / estimate (m) |",
        "|---|---|---:|---:|---:|---|---|",
    ]
    for r in results:
        o = r["objective"]
        lines.append(f"| {r['garment']} | {r['clip']} | {o['truth']:.2f} | "
                     f"{o['truth_limits']:.2f} | {o['estimate']:.2f} | "
                     f"{'yes' if o['truth'] < o['estimate'] else 'no'} | "
                     f"{r['height_truth']:.3f} / {r['height_estimate']:.3f} |")
    n_lower = sum(r["objective"]["truth"] < r["objective"]["estimate"] for r in results)
    lines += ["", f"The truth scores lower than the estimate on {n_lower} of {len(results)} "
              "sequences.", "",
              "How far each motion's frame 0 is from the rest (A) pose the initialisation starts "
              "from (mean vertex distance with the root rotation removed; *closest* is the "
              "closest frame of the whole motion): "
              + "; ".join(f"{c} {d['frame0']:.0f} mm (closest {d['min']:.0f} mm)"
                          for c, d in rest_distance.items()) + "."]
    staged = [r for r in results if "frame0_stages_mm" in r]
    if staged:
        stage_names = list(dict.fromkeys(n for r in staged for n in r["frame0_stages_mm"]))
        lines += [
            "",
            "### Frame 0 stage by stage",
            "",
            "Frame 0's vertex error (mm; all / hands / arms) after each stage of the "
            "initialisation (`BodyEstimate.frame0_stages`): the winning facing candidate "
            "(fitted without the arms), the arm placement (`_place_arms`), the frame-0 fit with "
            "the full outside penalty and the shape, and the final estimate (after tracking, "
            "the shape fit, smoothing and containment).",
            "",
            "| garment | motion | " + " | ".join(stage_names) + " |",
            "|---|---|" + "---|" * len(stage_names),
        ]
        for r in staged:
            st = r["frame0_stages_mm"]
            lines.append(f"| {r['garment']} | {r['clip']} | " + " | ".join(
                f"{st[n]['all']:.1f} / {st[n]['hands']:.1f} / {st[n]['arms']:.1f}"
                if n in st else "-" for n in stage_names) + " |")
        both = [r["frame0_stages_mm"] for r in staged
                if {"arms placed", "frame 0 fitted"} <= set(r["frame0_stages_mm"])]
        if both:
            placed = np.mean([st["arms placed"]["hands"] for st in both])
            fitted = np.mean([st["frame 0 fitted"]["hands"] for st in both])
            worse = sum(st["frame 0 fitted"]["all"] > st["arms placed"]["all"] for st in both)
            lines += ["", f"Hands at frame 0, averaged over the sequences: {placed:.1f} mm after "
                      f"the arm placement, {fitted:.1f} mm after the frame-0 fit; the frame-0 fit "
                      f"raises the whole body's error on {worse} of {len(both)} sequences."]
        timed = [r["stage_seconds"] for r in staged if r.get("stage_seconds")]
        if timed:
            per_stage = {k: sum(t.get(k, 0.0) for t in timed)
                         for k in dict.fromkeys(k for t in timed for k in t)}
            total = sum(per_stage.values())
            lines += ["", "Wall time per stage, summed over the sequences (s, share): "
                      + ", ".join(f"{k} {s:.0f} ({100 * s / total:.0f} %)"
                                  for k, s in per_stage.items()) + "."]
    lines += [
        "",
        "### Joint limits against the true motion",
        "",
        "Largest excess (rad) of the true pose over the estimation's `JOINT_LIMITS` (bones "
        "exceeding by more than 0.01 rad on some frame): the estimate cannot reach these poses "
        "without paying the limit penalty.",
        "",
    ]
    seen: dict[str, dict[str, float]] = {}
    for r in results:
        seen.setdefault(r["clip"], r["limit_violations"])
    for clip, viol in seen.items():
        text = ", ".join(f"{b} {v:.2f}" for b, v in sorted(viol.items(), key=lambda x: -x[1]))
        lines.append(f"- {clip}: {text or 'none'}")
    lines += [
        "",
        "### Facing at initialisation",
        "",
        "The initialisation tries both facings along the widest horizontal axis of frame 0 "
        "(`estimation.facing_candidates`), each also turned by the offsets "
        "`INIT_YAW_OFFSETS`, upright, and each facing's best (two per axis) also tilted "
        "forward by the further `INIT_PITCHES` (`estimation.root_start`); every candidate "
        "gets a global and a first pose fit without the arms, each facing's best then the "
        "whole start (bent legs, arms placed, frame 0 fitted), and the lowest frame-0 loss "
        "wins. Check of the two unturned "
        "candidates "
        "on Anny's rest pose turned by a known yaw (degrees):",
        "",
        "| true yaw | candidate 1 | candidate 2 | a candidate within 5 deg of the truth |",
        "|---:|---:|---:|---|",
    ]
    for deg, c1, c2 in yaw_rows:
        hit = min(abs(_wrap(c - deg)) for c in (c1, c2)) < 5
        lines.append(f"| {deg:.0f} | {c1:.1f} | {c2:.1f} | {'yes' if hit else 'no'} |")
    lines += ["", "Per sequence (degrees): true facing of frame 0 (the root's yaw), the "
              "candidates, the candidate kept, and the fitted frame-0 facing.", "",
              "| garment | motion | true | candidates | kept | fitted | fitted - true |",
              "|---|---|---:|---|---:|---:|---:|"]
    for r in results:
        c = ", ".join(f"{x:.0f}" for x in r["yaw_candidates"])
        lines.append(f"| {r['garment']} | {r['clip']} | {r['yaw_truth']:.1f} | {c} | "
                     f"{r['yaw_init']:.1f} | {r['yaw_fitted']:.1f} | "
                     f"{_wrap(r['yaw_fitted'] - r['yaw_truth']):.1f} |")
    lines += ["", "### Estimation logs", ""]
    for r in results:
        lines.append(f"- {r['garment']} / {r['clip']}: " + "; ".join(r["log"]))
    return lines


def _wrap(deg: float) -> float:
    return float((deg + 180.0) % 360.0 - 180.0)


def surface_table(cases: list[tuple[str, str]], body: Any, full_body: Any,
                  args: argparse.Namespace) -> int:
    """``--surface-only``: build every case's capture and print its surface measures."""
    rows = []
    for g, c in cases:
        if not g.startswith(HULL):
            continue
        start = time.perf_counter()
        r = run_case(g, c, body, full_body, None, args, {})
        s = r["surface"]
        rows.append(f"| {g} | {c} | {r['frames']} | {s['vertices']} | {s['faces']} | "
                    f"{s['components']} | {s['genus']} | {'yes' if s['watertight'] else 'no'} | "
                    f"{100 * s['inside_min']:.1f} | {100 * s['inside_nonhand_min']:.1f} | "
                    f"{100 * s['inside_hand_min']:.1f} | {s['stretch_p99_worst']:.2f} | "
                    f"{100 * s['edges_over_2x']:.2f} | {s['stretch_max']:.1f} | "
                    f"{s['folded_max']} | {s['template_frame']:.0f} | {s['hull_seconds']:.1f} | "
                    f"{s['carry_seconds']:.1f} | {time.perf_counter() - start:.1f} |")
        log(rows[-1])
    lines = ["# Capture-like surfaces of the known-truth report", "",
             f"`bench/known_truth_report.py --surface-only` ({args.frames} frames, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; load average "
             f"{os.getloadavg()[1]:.1f}).", "", *SURFACE_HEADER, *rows]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    log(f"wrote {args.out}")
    return 0


#: The capture-like surfaces' table (``--surface-only`` and the report's section).
SURFACE_HEADER = (
    "| garment | motion | frames | vertices | faces | components | genus | watertight "
    "| truth inside, worst frame % | non-hand % | hands % | edge stretch p99, worst frame "
    "| edges ever > 2x % | largest stretch | folded faces, worst frame | template frame "
    "| hull s | carry s | total s |",
    "|---|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation import EstimationOptions

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 sequences of 8 frames")
    ap.add_argument("--out", type=Path, default=None,
                    help="report path (default docs/results/known_truth.md; "
                         "known_truth_quick.md under /tmp with --quick)")
    ap.add_argument("--topology", default="notoes_collapse10pc")
    ap.add_argument("--frames", type=int, default=None, help="frames per sequence (20)")
    ap.add_argument("--step", type=int, default=4, help="CMU frame step (120 fps -> 30 fps)")
    ap.add_argument("--start", type=int, default=0, help="first raw CMU frame")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache/clothlayer/known_truth")
    ap.add_argument("--no-cache", action="store_true")
    ap.add_argument("--only", default="",
                    help="comma-separated garments or garment@motion to run (default all)")
    ap.add_argument("--cached-only", action="store_true",
                    help="write the report from cached sequences only; list the others as not run")
    ap.add_argument("--cases", choices=("all", "open", "capture-like"), default="all",
                    help="the open-hemmed captures, the capture-like ones (hull:...) or both")
    ap.add_argument("--template-frame", type=lambda v: None if v == "open" else int(v),
                    default=None, help="the frame capture-like surfaces are carved on: 'open' "
                    "(default), the frame whose arms touch the rest least (known_truth."
                    "open_frame), or a frame number. Against frame 0 the open frame left less of "
                    "the true body outside on the worst frame of 8 of the 14 capture-like "
                    "sequences (skirt under 002_04: 2.2 %% against 20.5 %%) and more on 5 (by at "
                    "most 2.1 points): a scan-like template with the arms apart")
    ap.add_argument("--surface-only", action="store_true",
                    help="build and measure the captures (topology, truth inside, stretch, time) "
                         "without estimating; prints a table (and writes --out, default "
                         "/tmp/known_truth_surfaces.md)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="an estimation option other than its default (the service's): "
                         "threads, init_iterations, track_iterations, refine_iterations, "
                         "margin, hand_weight or lowpass_frames, e.g. lowpass_frames=0 "
                         "(repeatable)")
    args = ap.parse_args(argv)
    if args.frames is None:
        args.frames = 8 if args.quick else 20
    if args.out is None:
        args.out = (Path("/tmp/known_truth_surfaces.md") if args.surface_only
                    else Path("/tmp/known_truth_quick.md") if args.quick
                    else REPO / "docs/results/known_truth.md")
    t_start = time.perf_counter()
    options = EstimationOptions()  # the service's protocol, as the crane report's
    options = dataclasses.replace(options, **dict(option_setting(options, s) for s in args.set))
    body = load_body_model(f"anny:{args.topology}")
    full_body = load_body_model("anny:anny-full")
    masks = regions(body)
    cases = _cases(args.quick, args.cases)
    if args.only:
        wanted = set(args.only.split(","))
        cases = [(g, c) for g, c in cases if g in wanted or f"{g}@{c}" in wanted]
    if args.surface_only:
        return surface_table(cases, body, full_body, args)
    measures: dict[str, Any] = {}
    for g in dict.fromkeys(base_garment(g) for g, _ in cases):
        binding, gbody = make_binding(g, body, full_body)
        measures[g] = garment_measure(binding, gbody, body)
        log(f"garment {g}: mean {measures[g]['mean_mm']:.1f} mm from the body")
    category = {g: "wide" if measures[base_garment(g)]["mean_mm"] > WIDE_MEAN_MM else "tight"
                for g, _ in cases}
    category.update({g: "wide" if m["mean_mm"] > WIDE_MEAN_MM else "tight"
                     for g, m in measures.items()})
    code = (*ESTIMATION_SOURCES, "clothlayer/known_truth.py", "clothlayer/synthetic.py",
            "clothlayer/bvh.py")
    keys = {hull: json.dumps({"options": repr(options), "topology": args.topology,
                              "code": source_digest(*code, *(
                                  ("clothlayer/capture_surface.py",
                                   "clothlayer/simulation.py") if hull else ())),
                              "frames": args.frames, "step": args.step, "start": args.start,
                              **({"template_frame": args.template_frame} if hull else {})})
            for hull in (False, True)}

    def case(g: str, c: str) -> dict[str, Any] | None:
        name = f"{g}@{c}"
        key = keys[g.startswith(HULL)]
        cache = args.cache / f"{name.replace(':', '-')}.json"
        if cache.exists() and not args.no_cache:
            data = json.loads(cache.read_text())
            if data.get("key") == key:
                log(f"{name}: cached ({data['result']['seconds']:.0f} s when measured)")
                return dict(data["result"])
        if args.cached_only:
            log(f"{name}: not cached, not run")
            return None
        r = run_case(g, c, body, full_body, options, args, masks)
        log(f"{name}: vertex {r['vertex_mm']:.1f} mm, joints {r['joint_mm']:.1f} mm, outside "
            f"{100 * r['outside_mean']:.2f} % (worst {100 * r['outside_worst']:.2f} %), "
            f"{r['s_per_frame']:.2f} s/frame")
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps({"key": key, "result": r}))
        return r

    computed = [(g, c, case(g, c)) for g, c in cases]
    results = [r for _, _, r in computed if r is not None]
    missing = [f"{g} / {c}" for g, c, r in computed if r is None]
    total = time.perf_counter() - t_start
    write_report(args.out, results, measures, category, args, options, yaw_check(body), total,
                 body, missing,
                 {c: distance_from_rest(body, c, args) for c in dict.fromkeys(c for _, c in cases)})
    log(f"wrote {args.out} in {total / 60:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
