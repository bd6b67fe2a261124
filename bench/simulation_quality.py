"""Simulation quality under fast motion: does every simulation stay within the report's limits?

Simulates the default skirt and dress (``clothlayer simulate``'s garments and resolution) on
the small body (``anny:notoes_collapse10pc``) under windows of fast mocap clips (a run, a
jump, a dance, a dribble with turns, the two CMU 131 takes) and one procedural walk, the
reference, and prints one row per sequence:

- ``s/frame``: simulation wall time per frame, preroll included;
- ``stretch``: mean and max edge length over its rest length (limit
  ``simulated_report.POOR_STRETCH``, 1.5x);
- ``pen``: deepest cloth vertex inside the body, mm (limit
  ``simulated_report.POOR_PENETRATION_MM``, 2 mm; the winding number's inside test, see
  :func:`inside_depth_mm`), and the share of vertex-frames deeper than that limit;
- ``exploded``: the first frame :func:`clothlayer.simulation.simulate_garment` would have
  refused (it raises :class:`~clothlayer.simulation.SimulationExploded`); here the check only
  records, so the row still has the whole sequence's figures;
- ``body m/s``: the body's fastest vertex (any vertex, hands included) between two frames;
- ``pin mm``: the deepest a vertex of the pinned band (``hang == 0``) lies inside the body;
- ``arm mm``: the deepest a forearm or hand vertex of the posed body lies inside its trunk and
  legs (the clip's own self-intersection, which no cloth can be outside of), and ``raw`` the
  same for the raw retarget, before :func:`clothlayer.bvh.clear_arms`;
- ``turn``: the largest extra upper-arm rotation ``clear_arms`` added (degrees), and ``jerk``
  the upper arms' largest second difference over frames, raw retarget > cleared (degrees: a
  pop would show as a jump the size of the turn).

What it found (December 2026, 16 sequences). Substeps are not the cause (CMU 131_01 0-2.5 s
at 10, 20, 40 substeps: 3.51x, 3.35x, 3.48x stretch; 16, 16, 25 mm), nor the collider's refit
(it is refitted every substep). The stretch and the explosions came from the retargeted
clip: the actor's rotations on Anny's wider hips put a forearm or hand up to 91 mm inside the
hips or belly (``raw``: 23-91 mm on the run, jump, dance and CMU 131 windows), and cloth
caught on it was dragged in and stretched to 3x. The retarget now ends with ``clear_arms``
(the smallest extra shoulder rotation keeping forearm and hand 12 mm outside, eased over
0.1 s): ``arm mm`` 0.0 on every sequence, at most 30.3 degrees of turn, the upper arms' jerk
within 0.7 degrees of the raw clip's, the walk and the dribble (arms clear) untouched, their
rows identical. Before -> after on this machine (commit ab27df5 -> cb7e64b): explosions 3
-> 0 (skirt jump, skirt 131_01 0-2.5 s, dress run); stretch within 1.5x on 6 -> 11 of 16
(skirt 131_01 0-2.5 s 3.49x -> 1.18x, dress run 3.42x -> 1.33x; worst left: skirt 131_01
from 2.5 s 2.09x, dress jump 1.89x); within every limit 2 -> 4 of 16 with the inside test
the bench used then (the pseudo-normal's), 5 of 16 with the winding number's it uses now
(both walks, the skirt on the run, the dance and 131_02: the dance's 62 mm was one skirt
vertex 62 mm from a fingertip, outside by the winding number and by the simulator's own
check).

What was left then was mostly the pinned band: it lies 2 mm or more inside the body in 10 of the 11
rows outside the limits (``pin mm``: dress 16-32 mm, skirt 16 and 20 mm on the jump and on
131_01 from 2.5 s, 2.9 on the dribble) and is the deepest cloth vertex in 9 (``pin mm``
equals ``pen mm``): the kinematic band follows one blended transform, a crouch or a bend
brings the body through it, and the solver cannot move a pinned vertex. Tried and reverted:
pushing the band's targets out of the body (three ways, the stretch got worse: a band buried
by a crouch cannot come out without stretching), and each band vertex riding its closest rest
triangle of the body (barycentric coordinates and an offset in the triangle's frame; measured
with the pseudo-normal test, whose depths may hold false insides like the dance's): skirt
jump 1.85x, 15 mm -> 2.40x, 53 mm (the band itself 15 -> 25 mm inside, most likely where the
belly folds onto the thighs), dribble 2.9 -> 72 mm, and the dress's top band, anchored
partly to the arms, exploded at frame 0 on every mocap row (7.6-11.0x; 2.84x on the walk);
that patch is not kept.

The band is now held by soft pins (``clothlayer.simulation.DEFAULT_PIN_STIFFNESS``, 50 N/m):
every band vertex keeps its mass and is tied to its target by a zero-length spring, so the
body's contact (1e4 N/m over the 5 mm thickness) pushes it out where the one transform takes
it in. Where the error came from first (scratch diagnosis, kinematic targets, no simulation):
on the dress every deepest band point lies inside an upper arm or forearm (the band stands
20-111 mm off the chest, 43 mm at the sides, and an arm lowered from the rest pose's A hangs
0-35 mm from the chest at the band's height, 8 mm on the jump, 4 on the dance, 0 on 131_01
0-2.5 s: the band passes through it); on the skirt (jump, 131_01 from 2.5 s) inside a thigh
raised against the belly by a crouch or a bend, where Anny's skin meets or overlaps itself
(131_01 from 2.5 s, along the ray from the band's centre through its deepest vertex: belly
surface at 107 mm, thigh from 111 to 223 mm, band at 123 mm). No transform of the band
avoids that: per-vertex weights (arms left out or not, smoothed around the ring or not) left
the targets 14-43 mm inside on the same rows, and the band's blend without the arms' weights
exploded the dress on the dance once it was soft; targets drawn to within 8 mm of the trunk
stretched the dress 2.8x at a walk (its band is cut 20-111 mm off the chest) and left the
skirt's band 8 mm inside the body. Before -> after on this machine (main 5aa9183 -> soft
pins; stretch max, pen mm, pin mm; no explosion in either):

==============  =========================  =========================
row             kinematic pins (before)    soft pins, 50 N/m (after)
==============  =========================  =========================
skirt walk      1.12  0.00  0.0            1.09  0.00  0.0
skirt run       1.21  0.00  0.0            1.16  0.00  0.0
skirt jump      1.62 15.71 15.7            1.57 13.44  5.4
skirt dance     1.16  1.05  1.1            1.15  0.00  0.0
skirt dribble   1.14  2.88  2.9            1.12  0.00  0.0
skirt 131_01a   1.18  3.62  0.0            1.26  1.91  0.0
skirt 131_01b   2.09 20.58 20.0            1.43 21.00  9.9
skirt 131_02    1.19  0.00  0.0            1.30  0.00  0.0
dress walk      1.10  0.00  0.0            1.09  0.00  0.0
dress run       1.33 15.81 15.8            1.40  0.53  0.0
dress jump      1.89 31.71 31.7            1.76  4.71  4.7
dress dance     1.65 31.80 31.8            1.36  0.00  0.0
dress dribble   1.15 18.79 18.8            1.11  1.00  0.0
dress 131_01a   1.33 28.41 28.4            1.57  4.21  4.2
dress 131_01b   1.65 29.79 29.8            1.80 12.99 13.0
dress 131_02    1.30 22.35 22.4            1.22  5.10  5.1
==============  =========================  =========================

Within every limit 5 -> 10 of 16; stretch within 1.5x 11 -> 12; the walks' rows no worse
(1.12 -> 1.09, 1.10 -> 1.09). The stiffness was chosen on these 16 rows (within the limits:
25 N/m 10 of 16 with a worst stretch of 1.92x, 50 N/m 10, 100 N/m 7, 200 N/m 6, 500 N/m 6
and the dress exploded on the dance; 1000 N/m, run on the jump and 131_01 from 2.5 s only,
left all four outside at 1.73-2.87x). The price: at 50 N/m the band sits below its targets,
13 mm on the skirt standing still and 12-19 mm at a walk (scratch measurement against the
kinematic run), where statics give 0.4 mm: VBD's solve is not converged at 5 iterations (20
iterations: 3.3 mm), and stiffer springs, which sag less (500 N/m: 1.3 mm), lose the gains
above. What is left:
the skirt's deepest vertices sit where a raised thigh meets or overlaps the belly (13-21 mm,
just below the band, rings 2-3), and the dress's band where the arm lies against the chest
(4-13 mm) and stretches where the arm pushes it aside (1.57-1.80x on the jump and 131_01).
The other procedural garments gain too (``--garments tshirt,trousers --only
walk,dance,131_02``, main -> soft pins; stretch max, pen mm, pin mm): tshirt walk 1.06 0.00 0.0
-> 1.07 0.00 0.0, dance 3.15 28.66 20.5 and exploded at frame 61 -> 1.89 28.75 4.1 and no
explosion, 131_02 1.90 31.57 31.6 -> 1.25 7.43 7.4; trousers walk 1.26 -> 1.22, dance 1.38
1.76 -> 1.18 0.00, 131_02 1.31 -> 1.20 (0 mm in both).
Also tried, not kept: a detection gap of 30 mm instead of 10 (on the 10 rows run, all within
0.01x and 0.1 mm but skirt 131_01 0-2.5 s, 1.91 -> 0.00 mm), a
contact stiffness of 3e4 N/m (stretch worse: dress 131_01 1.95x and 2.04x), and letting a pin
go while its target is inside the body (spring scaled down to 0 over 5 mm of depth: the dress's
stretch fell to 1.17-1.58x but its run rose to 1.51x and the skirt's band sank to 12-18 mm,
9 of 16 within the limits).

The correction's cost (``--retarget-cost``, CMU 131_01 whole, 995 frames at 120 fps, load
1-2 on 2 cores): the retarget takes 2.8 s instead of 0.20 s on the small body, and 3.0 s
instead of 0.22 s on the full one, which is solved on the small topology (the same pose
parameters; solved on its own 27,000-triangle trunk it took 9.7 s in the same conditions).

Takes about 5-10 minutes at one core. Run (``nice`` and one thread on a shared machine)::

    OMP_NUM_THREADS=1 nice -n 19 .venv/bin/python bench/simulation_quality.py
    ... bench/simulation_quality.py --garments skirt --only jump,walk --json out.json
    ... bench/simulation_quality.py --retarget-cost
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SHARED
from simulated_report import POOR_PENETRATION_MM, POOR_STRETCH

import clothlayer.simulation as simulation
from clothlayer.body import load_body_model
from clothlayer.body.anny_model import AnnyBody
from clothlayer.body.skinning import skin
from clothlayer.cli_simulate import _clip_motions
from clothlayer.garment_sizes import DEFAULT_SIZES, sized_garment
from clothlayer.motion import WalkParameters, walk
from clothlayer.typed import FloatArray

TOPOLOGY = "notoes_collapse10pc"
FPS = 30.0
#: ``clothlayer simulate``'s defaults: ring-grid resolution, solver settings.
RINGS, AROUND = 16, 48
SUBSTEPS, ITERATIONS, PREROLL = 10, 5, 20
MOTION = SHARED / "data/motion"
#: name -> BVH window (``clothlayer simulate --bvh`` syntax) or ``walk:<speed>``. Windows of
#: 2-3 s with the clip's fastest stretch in them.
SEQUENCES: dict[str, str] = {
    "walk": "walk:1.0",
    "run_002_03": f"{MOTION}/cmu-cc/002_03.bvh",
    "jump_002_04": f"{MOTION}/cmu-cc/002_04.bvh:0.5s-3.5s",
    "dance_005_02": f"{MOTION}/cmu-cc/005_02.bvh:2s-5s",
    "dribble_006_10": f"{MOTION}/cmu-cc/006_10.bvh:3s-6s",
    "cmu_131_01a": f"{MOTION}/cmu/scaled_131_01.bvh:0s-2.5s",
    "cmu_131_01b": f"{MOTION}/cmu/scaled_131_01.bvh:2.5s-5s",
    "cmu_131_02": f"{MOTION}/cmu/scaled_131_02.bvh:3s-5.5s",
}
WALK_FRAMES = 60
_ARM = ("lowerarm", "wrist", "finger", "metacarpal", "hand")
_ANY_ARM = ("clavicle", "shoulder", "upperarm", *_ARM)


def motion(body: AnnyBody, spec: str, keep_arms_clear: bool = True
           ) -> tuple[FloatArray, FloatArray]:
    """Pose ``(T, J, 3)`` and translation ``(T, 3)`` of a :data:`SEQUENCES` entry at 30 fps
    (``keep_arms_clear=False``: the raw retarget, before :func:`clothlayer.bvh.clear_arms`)."""
    if spec.startswith("walk:"):
        return walk(body.joint_names, WALK_FRAMES, FPS, WalkParameters(speed=float(spec[5:])))
    _, pose, translation, _ = _clip_motions(spec, body, FPS, 0, "auto", False,
                                            keep_arms_clear)[0]
    return pose, translation


def arm_change(body: AnnyBody, raw: FloatArray, pose: FloatArray) -> tuple[float, float, float]:
    """How :func:`clothlayer.bvh.clear_arms` changed the upper arms: the largest extra
    rotation, and the largest second difference over frames of their rotation vectors in
    the raw retarget and after it (degrees; a pop would show as a second difference the size
    of the correction)."""
    from scipy.spatial.transform import Rotation

    arms = [body.joint_names.index(f"upperarm01.{s}") for s in "LR"]
    turn = (Rotation.from_rotvec(pose[:, arms].reshape(-1, 3))
            * Rotation.from_rotvec(raw[:, arms].reshape(-1, 3)).inv()).magnitude()
    jerk = [float(np.abs(np.diff(p[:, arms], 2, axis=0)).max()) if len(p) > 2 else 0.0
            for p in (raw, pose)]
    return float(np.degrees(turn.max())), float(np.degrees(jerk[0])), float(np.degrees(jerk[1]))


@contextmanager
def recorded_explosions() -> Iterator[list[tuple[int, str]]]:
    """While active, :func:`simulate_garment`'s explosion check records (frame, reason)
    instead of raising, so an exploding sequence still gets its figures."""
    found: list[tuple[int, str]] = []
    check = simulation._check_frame

    def record(x: FloatArray, frame: int, *args: Any) -> None:
        try:
            check(x, frame, *args)
        except simulation.SimulationExploded as exc:
            found.append((frame, exc.message))

    simulation._check_frame = record  # type: ignore[assignment]
    try:
        yield found
    finally:
        simulation._check_frame = check  # type: ignore[assignment]


def inside_depth_mm(body: AnnyBody, frames: FloatArray, points: FloatArray) -> FloatArray:
    """Depth of points ``(T, n, 3)`` inside the posed body ``(T, V, 3)``, mm, ``(T, n)``.

    The winding number's inside test, as :func:`clothlayer.simulation.simulate_garment`'s
    own check: the closest point's pseudo-normal (``BodySurface``) called a skirt vertex 62 mm
    from a fingertip 62 mm inside (the dance, where the hand nears the hip and the fingers
    intersect each other), which no finger is thick enough for.
    """
    import warp as wp

    pts = np.ascontiguousarray(points, dtype=np.float32)
    body_pts = np.ascontiguousarray(frames, dtype=np.float32)
    mesh = wp.Mesh(points=wp.array(body_pts[0], dtype=wp.vec3, device="cpu"),
                   indices=wp.array(body.faces.ravel().astype(np.int32), dtype=wp.int32,
                                    device="cpu"))
    depth = wp.zeros(pts.shape[1], dtype=float, device="cpu")
    out = np.zeros(pts.shape[:2])
    for t in range(len(pts)):
        mesh.points.assign(body_pts[t])
        mesh.refit()
        wp.launch(simulation._depth_kernel(), dim=pts.shape[1], device="cpu",
                  inputs=[mesh.id, wp.array(pts[t], dtype=wp.vec3, device="cpu"), 1.0, depth])
        out[t] = depth.numpy()
    return 1000.0 * out


def arm_depth_mm(body: AnnyBody, frames: FloatArray) -> float:
    """Deepest forearm or hand vertex inside the rest of the body (trunk, legs, head), mm.

    The sign is the winding number's (the trunk without its arms is open at the shoulders,
    where a pseudo-normal sign is meaningless; the forearms and hands that matter here are at
    the hips, far from those holes).
    """
    import warp as wp

    dominant = np.asarray(body.skinning_weights.argmax(axis=1)).ravel()
    names = np.asarray(body.joint_names)
    arm = np.array([any(k in n for k in _ANY_ARM) for n in names])[dominant]
    lower = np.flatnonzero(np.array([any(k in n for k in _ARM) for n in names])[dominant])
    faces = body.faces[~arm[body.faces].any(axis=1)]
    points = np.ascontiguousarray(frames, dtype=np.float32)
    mesh = wp.Mesh(points=wp.array(points[0], dtype=wp.vec3, device="cpu"),
                   indices=wp.array(faces.ravel().astype(np.int32), dtype=wp.int32,
                                    device="cpu"))
    depth = wp.zeros(lower.size, dtype=float, device="cpu")
    deepest = 0.0
    for frame in points:
        mesh.points.assign(frame)
        mesh.refit()
        wp.launch(simulation._depth_kernel(), dim=lower.size, device="cpu",
                  inputs=[mesh.id, wp.array(frame[lower], dtype=wp.vec3, device="cpu"), 0.5,
                          depth])
        deepest = max(deepest, float(depth.numpy().max()))
    return 1000.0 * deepest


def run_one(body: AnnyBody, kind: str, name: str, spec: str) -> dict[str, Any]:
    """Simulate one garment under one sequence and measure it."""
    rest = body.rest_vertices({})
    garment = sized_garment(kind, body, rest, DEFAULT_SIZES[kind], n_rings=RINGS,
                            n_around=AROUND)
    pose, translation = motion(body, spec)
    raw, _ = motion(body, spec, keep_arms_clear=False)
    frames = skin(body.skinning_weights, body.joint_transforms({}, pose, translation), rest)
    raw_frames = skin(body.skinning_weights, body.joint_transforms({}, raw, translation), rest)
    turn, jerk_raw, jerk = arm_change(body, raw, pose)
    with recorded_explosions() as explosions:
        result = simulation.simulate_garment(body, garment, pose=pose, translation=translation,
                                             fps=FPS, substeps=SUBSTEPS,
                                             iterations=ITERATIONS, preroll_frames=PREROLL,
                                             name=name)
    cloth = result.clothing.vertices
    depth = inside_depth_mm(body, frames, cloth)
    pinned = np.flatnonzero(garment.hang == 0)
    pin = float(depth[:, pinned].max())
    speed = float(np.linalg.norm(np.diff(frames, axis=0), axis=2).max() * FPS)
    report = result.report()
    return {
        "garment": kind, "sequence": name, "frames": len(pose),
        "s_per_frame": round(result.seconds_per_frame, 3),
        "stretch_mean": round(report["stretch_mean"], 4),
        "stretch_max": round(report["stretch_max"], 3),
        "penetration_mm_max": round(float(depth.max()), 2),
        "deeper_than_limit": round(float((depth > POOR_PENETRATION_MM).mean()), 5),
        "exploded_frame": explosions[0][0] if explosions else None,
        "exploded": explosions[0][1] if explosions else None,
        "body_max_speed": round(speed, 2),
        "pin_depth_mm": round(pin, 2),
        "arm_depth_mm": round(arm_depth_mm(body, frames), 1),
        "raw_arm_depth_mm": round(arm_depth_mm(body, raw_frames), 1),
        "arm_turn_deg": round(turn, 1),
        "arm_jerk_deg": [round(jerk_raw, 1), round(jerk, 1)],
        "poor": bool(report["stretch_max"] > POOR_STRETCH
                     or depth.max() > POOR_PENETRATION_MM or explosions),
    }


def retarget_cost(repeat: int = 2) -> None:
    """What :func:`clothlayer.bvh.clear_arms` adds to reading a clip: CMU 131_01 whole (995
    frames at 120 fps) retargeted onto the small and the full Anny, with and without it, run
    in turn (``_common.alternated``), median seconds."""
    from _common import alternated

    from clothlayer.bvh import parse_bvh, retarget

    clip = parse_bvh(MOTION / "cmu/scaled_131_01.bvh")
    for topology in (TOPOLOGY, "anny"):
        body = load_body_model(f"anny:{topology}")
        retarget(clip, body)  # warm-up: kernels, the body's caches
        timed = alternated(lambda b=body: retarget(clip, b),
                           lambda b=body: retarget(clip, b, keep_arms_clear=False), repeat)
        print(f"retarget {topology}: {timed.baseline_median:.2f} s raw, "
              f"{timed.candidate_median:.2f} s with clear_arms ({clip.frames.shape[0]} frames)",
              flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--garments", default="skirt,dress",
                        help="comma-separated procedural garments (default skirt,dress)")
    parser.add_argument("--only", default="",
                        help="comma-separated substrings of sequence names to run")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    parser.add_argument("--retarget-cost", action="store_true",
                        help="only time the retarget with and without clear_arms")
    args = parser.parse_args()
    if args.retarget_cost:
        retarget_cost()
        return
    body = load_body_model(f"anny:{TOPOLOGY}")
    wanted = [w for w in args.only.split(",") if w]
    sequences = {n: s for n, s in SEQUENCES.items() if not wanted or any(w in n for w in wanted)}
    header = (f"{'garment':7s} {'sequence':15s} {'frames':>6s} {'s/frame':>7s} "
              f"{'stretch':>7s} {'max':>6s} {'pen mm':>7s} {'>2mm %':>7s} {'body m/s':>8s} "
              f"{'pin mm':>6s} {'arm mm':>6s} {'raw':>5s} {'turn':>5s} {'jerk':>11s}  exploded")
    print(header, flush=True)
    rows = []
    started = time.perf_counter()
    for kind in args.garments.split(","):
        for name, spec in sequences.items():
            r = run_one(body, kind, name, spec)
            rows.append(r)
            boom = "-" if r["exploded_frame"] is None else f"frame {r['exploded_frame']}"
            print(f"{kind:7s} {name:15s} {r['frames']:6d} {r['s_per_frame']:7.3f} "
                  f"{r['stretch_mean']:7.4f} {r['stretch_max']:6.2f} "
                  f"{r['penetration_mm_max']:7.2f} {100 * r['deeper_than_limit']:7.3f} "
                  f"{r['body_max_speed']:8.2f} {r['pin_depth_mm']:6.1f} "
                  f"{r['arm_depth_mm']:6.1f} {r['raw_arm_depth_mm']:5.1f} "
                  f"{r['arm_turn_deg']:5.1f} "
                  f"{r['arm_jerk_deg'][0]:5.1f}>{r['arm_jerk_deg'][1]:5.1f}"
                  f"  {boom}{'  POOR' if r['poor'] else ''}",
                  flush=True)
    poor = [f"{r['garment']}/{r['sequence']}" for r in rows if r["poor"]]
    print(f"{len(rows) - len(poor)} of {len(rows)} within the limits (stretch <= "
          f"{POOR_STRETCH:g}x, penetration <= {POOR_PENETRATION_MM:g} mm, no explosion)"
          + (f"; outside: {', '.join(poor)}" if poor else "")
          + f"; {time.perf_counter() - started:.0f} s", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
