"""The stages in order (:func:`estimate_body`): frame 0's start and fit, tracking, one shape on key
frames, smoothing, containment (see the package docstring)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from clothlayer.body.anny_model import AnnyBody, load_body_model
from clothlayer.errors import ValidationError
from clothlayer.estimation.arms import (
    ARM_ITERATIONS,
    _arm_columns,
    _arm_sides,
    _dominant_bones,
    _place_arms,
)
from clothlayer.estimation.containment import contain
from clothlayer.estimation.geometry import outside_report, vertex_normals
from clothlayer.estimation.objective import LEARNING_RATE, _adam, _hand_weight, _Objective
from clothlayer.estimation.options import EstimationOptions
from clothlayer.estimation.result import BodyEstimate, _StageClock
from clothlayer.estimation.smoothing import CHUNK_FRAMES, lowpass, refit_chunks
from clothlayer.estimation.start import Facing, bent_legs, best_facings, fit_frame0
from clothlayer.estimation.tracking import TRACK_LEARNING_RATE, track
from clothlayer.sequence import BodySequence, MeshSequence
from clothlayer.typed import FloatArray, IntArray

#: The Anny topology every stage fits on. Anny's topologies share one skeleton and one shape
#: space (the same parameters put every joint in the same place, to 1e-12 m), so the fitted
#: parameters are the body's on any of them and the result is posed on the caller's. This
#: one's 1,229 vertices lie on the full body's surface (0.05 mm mean off it) and the full
#: surface within 1.9 mm (mean; 5.8 mm p95, toes and fingers most) of it, while an
#: iteration costs several times less than on ``anny``'s 13,718 vertices (nearest-point
#: queries, winding numbers, skinning and normals all scale with them).
FIT_TOPOLOGY = "notoes_collapse10pc"
#: Frames the one shape of the sequence is fitted on jointly (one Adam batch), spread evenly
#: over it.
KEY_FRAMES = 8


def fitting_body(body: AnnyBody) -> AnnyBody:
    """The body the stages fit: :data:`FIT_TOPOLOGY`, or ``body`` if it has no more vertices."""
    proxy = load_body_model(f"anny:{FIT_TOPOLOGY}")
    return body if body.n_vertices <= proxy.n_vertices else proxy


def _posed(body: AnnyBody, bones: list[int], p: FloatArray, t: FloatArray,
           logits: FloatArray) -> FloatArray:
    """Frame 0 ``(V, 3)`` of the fitted bones' pose ``p`` ``(1, J', 3)``, translation ``t``
    ``(1, 3)`` and shape logits ``(S,)``, posed on ``body``."""
    pose = np.zeros((1, body.n_joints, 3))
    pose[0, bones] = p[0]
    phen = dict(zip(body.shape_names, 1 / (1 + np.exp(-logits)), strict=True))
    return body.posed_vertices(phen, pose, t)[0]


Frame0 = tuple[FloatArray, FloatArray, FloatArray, float, float, float, dict[str, FloatArray]]


def frame0_start(obj: _Objective, f0: IntArray, side: Facing, trans: FloatArray,
                 logits: FloatArray, o: EstimationOptions, say: Callable[[str], None],
                 clock: _StageClock, result_body: AnnyBody, without_arms: Any,
                 all_weights: Any, dominant: list[str], arm_vertices: IntArray) -> Frame0:
    """Frame 0's whole start from one facing (:func:`best_facings`): the legs' starts refit
    it from bent legs; the arms are placed on the straight-legged torso, and frame 0's fit
    runs from it and from the best bent start that scored lower, with those arms and with
    arms placed on the bent torso itself (:data:`~clothlayer.estimation.start._LEG_STARTS`);
    the lowest loss wins.

    Returns
    -------
    Frame0
        Pose ``(1, J', 3)``, translation ``(1, 3)``, shape logits ``(S,)``, loss, yaw
        (radians), pitch (degrees) and frame 0 after each stage, posed on ``result_body``.
    """
    import torch

    def posed(p: FloatArray, t: FloatArray, lg: FloatArray) -> FloatArray:
        return _posed(result_body, obj.bones, p, t, lg)

    def place(pose: FloatArray, t: FloatArray) -> tuple[FloatArray, str]:
        """The arms placed on ``pose``'s torso (under the facing fit's outside penalty), their
        clothing kept as frame 0's arm targets."""
        obj.arm_targets = None
        obj.outside_scale = 0.2
        placed, line, targets = _place_arms(obj, pose, t, logits, dominant,
                                            o.scaled(ARM_ITERATIONS, "init_iterations"))
        if len(targets):
            obj.arm_targets = (torch.from_numpy(targets), torch.from_numpy(arm_vertices))
        obj.outside_scale = 1.0
        return placed, line

    obj.vertex_weight = without_arms
    obj.nn_cache = None  # correspondences of the other side's fit
    bent = bent_legs(obj, f0, side, trans, logits, o, say)
    _, p0, t0, yaw, pitch = side
    stages = {"facing": posed(p0, t0, logits)}
    clock.lap("init")
    obj.vertex_weight = all_weights
    p0, line = place(p0, t0)
    say(line)
    stages["arms placed"] = posed(p0, t0, logits)
    say(f"arms: placed in {clock.lap('arms'):.1f} s")
    fitted = fit_frame0(obj, f0, p0, t0, logits, o)
    if bent is not None:  # the bent legs' root, torso and legs with the placed arms
        arms = _arm_columns(obj)
        p_bent = bent[1].copy()
        p_bent[:, arms] = p0[:, arms]
        from_bent = fit_frame0(obj, f0, p_bent, bent[2], logits, o)
        say(f"init: frame 0 from the bent legs -> loss {from_bent[3]:.4f} (straight "
            f"{fitted[3]:.4f})")
        if from_bent[3] < fitted[3]:
            fitted = from_bent
        clock.lap("frame 0")
        p_own, _ = place(bent[1], bent[2])
        clock.lap("arms")
        own = fit_frame0(obj, f0, p_own, bent[2], logits, o)
        say(f"init: frame 0 from the bent legs, arms placed on them -> loss {own[3]:.4f}")
        if own[3] < fitted[3]:
            fitted = own
    obj.arm_targets = None
    p, t, lg, loss = fitted
    stages["frame 0 fitted"] = posed(p, t, lg)
    clock.lap("frame 0")
    say(f"init: frame 0 from facing {np.degrees(yaw):.1f} deg -> loss {loss:.4f}")
    return p, t, lg, loss, yaw, pitch, stages


def estimate_body(
    clothing: MeshSequence, body: AnnyBody, options: EstimationOptions | None = None, *,
    progress: Callable[[str], None] | None = None,
    check: Callable[[], None] | None = None,
) -> BodyEstimate:
    """Fit one Anny shape and a pose and translation per frame inside a clothed sequence.

    Parameters
    ----------
    clothing : MeshSequence
        The dressed actor in the library frame (metres, Z-up; convert with
        :func:`clothlayer.units.resolve_units_and_axis` and
        :func:`clothlayer.sequence.to_canonical_frame`). Any facing and position.
    body : AnnyBody
        The body model of the result (``anny`` for production); the stages fit on
        :func:`fitting_body` and the result is posed, and measured, on this one.
    options : EstimationOptions, optional
    progress : callable, optional
        Receives one line per stage, for a job log.
    check : callable, optional
        Called about once a second from inside every stage; an exception it raises (a
        cancelled job) stops the estimation.

    Returns
    -------
    BodyEstimate
    """
    import torch

    o = options or EstimationOptions()
    started = time.perf_counter()
    clock = _StageClock(started)
    log: list[str] = []

    def say(line: str) -> None:
        log.append(line)
        if progress is not None:
            progress(line)

    prev_threads = torch.get_num_threads()
    torch.set_num_threads(o.threads)
    try:
        cloth = clothing.vertices
        n_t = clothing.n_frames
        height = float(cloth[0, :, 2].max() - cloth[0, :, 2].min())
        if not 0.5 < height < 2.6:
            raise ValidationError(
                f"the clothed person is {height:.3f} m tall; expected metres, Z-up",
                file=clothing.source or None, frame=0, field="vertices", value=height)
        normals = vertex_normals(cloth, clothing.faces)
        result_body, body = body, fitting_body(body)
        obj = _Objective(body, cloth, normals, o, _hand_weight(body, o.hand_weight),
                         clothing.faces)
        obj.check = check
        logits: FloatArray = np.zeros(len(body.shape_names))
        rest = body.posed_vertices({}, *body.zero_pose(1))[0]
        centre = cloth[:, :, :2].mean(1)
        trans = np.zeros((n_t, 3))
        trans[:, :2] = centre
        trans[:, 2] = cloth[:, :, 2].min(1) - rest[:, 2].min()

        # 1. frame 0: every facing candidate gets the global fit (root only, weak outside
        #    penalty, neutral shape) and a first full-pose fit without the arms; the best of
        #    each side (front, back) then gets the whole start (bent legs, arms placed, frame
        #    0 fitted at full outside strength with the shape freed) and the lower loss wins
        f0 = np.array([0])
        all_weights = obj.vertex_weight
        dominant = _dominant_bones(body)
        arm_vertices = np.flatnonzero(_arm_sides(dominant))
        not_arm = np.ones(body.n_vertices)  # the arms are placed after the facing: leave them out
        not_arm[arm_vertices] = 0.0
        without_arms = all_weights * torch.from_numpy(not_arm)
        obj.vertex_weight = without_arms
        sides = best_facings(obj, f0, cloth[0], trans[:1], logits, o, say)
        clock.lap("init")
        starts = [frame0_start(obj, f0, side, trans[:1], logits, o, say, clock, result_body,
                               without_arms, all_weights, dominant, arm_vertices)
                  for side in sides]  # two: inherent
        p0, t0, logits, loss, yaw_best, pitch_best, stages = min(starts, key=lambda s: s[3])
        obj.vertex_weight = all_weights
        say(f"init: frame 0 fitted from facing {np.degrees(yaw_best):.1f} deg, pitch "
            f"{pitch_best:.1f} deg, loss {loss:.4f}")

        # 2. tracking, frame by frame from the previous one (constant-velocity start)
        pose_all, per_frame = track(obj, cloth, centre, p0, t0, trans, logits, o, say)
        clock.lap("tracking")
        say(f"tracking: {n_t - 1} frames, {per_frame:.2f} s per frame")

        # 3. one shape for the sequence, fitted jointly on key frames
        keys = np.unique(np.linspace(0, n_t - 1, min(KEY_FRAMES, n_t)).astype(int))
        # key frames far apart: their second differences are motion, not jitter
        consecutive = bool(np.all(np.diff(keys) == 1))
        p, t, logits, loss = _adam(obj, keys, pose_all[keys], trans[keys], logits,
                                   o.refine_iterations, fit_shape=True, lr=LEARNING_RATE,
                                   temporal=consecutive, pose_lr=TRACK_LEARNING_RATE)
        pose_all[keys], trans[keys] = p, t
        clock.lap("shape")
        say(f"shape: fitted on {len(keys)} key frames, loss {loss:.4f}")

        # 4. whole-sequence smoothing pass, chunk by chunk with the temporal term
        loss = refit_chunks(obj, pose_all, trans, logits, list(range(0, n_t, CHUNK_FRAMES)),
                            o.refine_iterations)
        clock.lap("smoothing")
        say(f"smoothing: {n_t} frames in chunks of {CHUNK_FRAMES}, last loss {loss:.4f}")

        if o.lowpass_frames > 1 and n_t > 2:
            # 4b. low-pass (:func:`lowpass`)
            lowpass(pose_all, trans, o.lowpass_frames)
            say(f"low-pass: pose and translation averaged over {o.lowpass_frames} frames")
        full = np.zeros((n_t, body.n_joints, 3))
        shape = {n: float(v) for n, v in zip(body.shape_names,
                                              1 / (1 + np.exp(-logits)), strict=True)}
        not_hand = _hand_weight(body, 0.0) > 0

        def report() -> tuple[FloatArray, FloatArray, FloatArray]:
            full[:, obj.bones] = pose_all
            v = body.posed_vertices(shape, full, trans)
            return (v, *outside_report(v, cloth, normals, mask=not_hand, inside=obj.winding))

        # 5. containment: chunks whose worst frame pokes out get a stronger outside penalty
        verts, frac, worst = contain(obj, pose_all, trans, logits, report, say)
        clock.lap("containment")
        if result_body is not body:  # the fitted parameters on the caller's topology
            not_hand = _hand_weight(result_body, 0.0) > 0
            verts = result_body.posed_vertices(shape, full, trans)
            frac, worst = outside_report(verts, cloth, normals, mask=not_hand,
                                         inside=obj.winding)
            say(f"result: posed on {result_body.name} ({result_body.n_vertices} vertices), "
                f"fitted on {body.name} ({body.n_vertices})")
            clock.lap("result")
        seconds = time.perf_counter() - started
        say(f"done in {seconds:.1f} s: {100 * frac.mean():.2f} % of non-hand body vertices > 5 mm "
            f"outside on average (worst frame {100 * frac.max():.2f} %)")
        seq = BodySequence(shape=shape, pose=full, translation=trans, model=result_body.name,
                           source=clothing.source)
        return BodyEstimate(seq, verts, frac, worst, float(yaw_best), seconds, log,
                            frame0_stages=stages, stage_seconds=dict(clock.seconds))
    finally:
        torch.set_num_threads(prev_threads)
