"""The arm placement of frame 0: both arms moved onto the clothing the rest of the body leaves
unexplained, from several start poses (:func:`_place_arms`), and its helpers."""

from __future__ import annotations

from typing import Any

import numpy as np

from clothlayer.body.anny_model import AnnyBody
from clothlayer.estimation.objective import ARM_SIGMA, LEARNING_RATE, WEIGHTS, _Objective
from clothlayer.typed import FloatArray

#: Vertices whose dominant skinning bone starts with one of these belong to an arm (its side
#: is the bone name's last letter); :func:`_place_arms` fits them apart from the rest.
_ARM_BONES = ("clavicle", "shoulder", "upperarm", "lowerarm", "wrist", "finger", "metacarpal")
#: The arm placement covers clothing above the hips less this share of the body's height
#: (mid-thigh: a hanging hand, not a skirt's hem).
_ARM_FLOOR = 0.15
#: The bones :func:`_place_arms` moves, per side.
_ARM_FITTED = ("clavicle", "upperarm01", "lowerarm01", "wrist")
#: Starts of the arm placement (:func:`_place_arms`): the direction of the upper arm and of the
#: forearm in the chest's frame, (outward, forward, up), both arms alike; None keeps the
#: arms as the facing fit left them (the rest pose's A).
_ARM_STARTS: dict[str, tuple[tuple[float, float, float], ...] | None] = {
    "as fitted": None,
    "hanging": ((0.2, 0.0, -1.0), (0.1, 0.1, -1.0)),
    "forearm forward": ((0.15, 0.0, -1.0), (0.0, 1.0, 0.0)),
    "forearm across": ((0.15, 0.2, -1.0), (-1.0, 1.0, 0.0)),
    "reaching": ((0.0, 1.0, 0.0), (0.0, 1.0, 0.0)),
    "out": ((1.0, 0.0, 0.3), (1.0, 0.0, 0.3)),
}
#: Adam steps of the arm placement from each start at the default ``init_iterations`` (in
#: proportion otherwise, :meth:`~clothlayer.estimation.options.EstimationOptions.scaled`). The
#: facing candidates are fitted without the arm vertices in the body-side terms, then both arms are
#: moved together to cover the clothing the rest of the body leaves unexplained: from the rest
#: pose's A the outside penalty pushes hanging or bent arms into the torso, where nothing sees them
#: (known-truth report, the shirt under CMU clip 131_01: 82.8 mm before the placement and the
#: capture fix that came with it, 29.9 with one arm per side of the body, 16.5 with both arms
#: together, 9.6 from several starts with :data:`ARM_INSIDE` and
#: :data:`~clothlayer.estimation.objective.ARM_KEEP`).
ARM_ITERATIONS = 100
#: Weight of the placement's pull of every arm vertex towards the clothing it is placed on
#: (without it the arm only has to reach that clothing).
ARM_BACK = 1.0
#: Weight of a last placement stage (half the steps) that also pulls the arm vertices inside
#: the clothing they are placed on. The placed arms reached their clothing but stuck out of it,
#: and the next stage's outside penalty pulled them into the torso rather than back into their
#: sleeves.
ARM_INSIDE = 1.0
#: Degrees: every start of the arm placement is also run with both clavicles turned so that the
#: shoulder joint lies this far above the clavicle's head, straight out in the chest's frame,
#: and each arm keeps the start that scores lowest (each costs one placement per start). The
#: facing fit leaves the arm vertices out, so the clavicles end wherever the clothing term
#: dragged them, and the placement does not lift a dropped shoulder by 7 cm (known truth,
#: male_worksuit01 under CMU clip 131_01: Anny's rest clavicle falls 8 degrees, the retargeted
#: clip's rises 25, the facing fit's fell further; the right upper arm ended 71 mm from the
#: truth from every arm start, 15 mm from a shrug of 25 degrees, which the placement's own
#: score preferred, 0.276 against 0.329).
ARM_SHRUGS = (25.0,)
#: Metres: scale of the saturating distances that choose among the placement's starts and
#: pair the two arms; the fits themselves reach with the wider
#: :data:`~clothlayer.estimation.objective.ARM_SIGMA`, to pull an arm from afar. A capture
#: wraps a visible arm within a few centimetres (the capture-like hull lies 5-15 mm over the
#: skin), so an arm where it really is scores as covered at this scale, while clothing that
#: no body part explains - a dress's loose front, falling from the bust of a leaning dancer
#: - cannot be covered by any arm. Scored at ARM_SIGMA the same starts preferred forearms
#: laid across that front, half covering it, over arms hanging at the sides where the
#: capture showed them (frame 0 of the capture-like known truth, bench/estimation_frame0.py:
#: the simulated dress under the dance CC 005_02 102.0 -> 66.3 mm, hands 394 -> 210; skirt
#: under the walk CC 002_01 53.5 -> 29.5; dress under CMU 131_02 58.7 -> 38.9; mean of the
#: 14 cases 45.5 -> see the known-truth report).
ARM_SCORE_SIGMA = 0.03


def _dominant_bones(body: AnnyBody) -> list[str]:
    """Per body vertex, the name of the bone with the largest skinning weight."""
    return [body.joint_names[j] for j in body.dominant_joints()]


def _arm_sides(dominant: list[str]) -> FloatArray:
    """Per body vertex: +1 on the left arm, -1 on the right arm, 0 elsewhere, ``(V,)``."""
    return np.array([(1.0 if n.endswith(".L") else -1.0) if n.startswith(_ARM_BONES) else 0.0
                     for n in dominant])


def _arm_columns(objective: _Objective) -> list[int]:
    """Columns of the fitted-bone pose ``(J', 3)`` that :func:`_place_arms` moves: each of
    :data:`_ARM_FITTED` on the left, then on the right."""
    names = [objective.body.joint_names[j] for j in objective.bones]
    return [names.index(f"{b}.{letter}") for letter in "LR" for b in _ARM_FITTED]


def _turn_bone(objective: _Objective, pose: FloatArray, trans: FloatArray,
               rest: tuple[Any, Any], column: int, end: int, direction: FloatArray,
               ) -> FloatArray:
    """Turn one fitted bone in the world so that the head of joint ``end`` lies along
    ``direction`` from the bone's head; its descendants turn with it.

    Parameters
    ----------
    pose : (1, J', 3) float
        Fitted-bone rotation vectors.
    trans : (1, 3) float
    rest : tuple
        :meth:`_Objective.rest` of the shape.
    column : int
        The bone's column in ``pose``.
    end : int
        Joint index of the bone's end (a descendant's head).
    direction : (3,) float
        World direction, any length.

    Returns
    -------
    (1, J', 3) float64
        ``pose`` with the bone's rotation changed.
    """
    import torch
    from scipy.spatial.transform import Rotation

    t = torch.from_numpy(np.asarray(trans, dtype=np.float64))
    j = objective.bones[column]

    def frames(p: FloatArray) -> FloatArray:
        with torch.no_grad():
            return np.asarray(objective.bone_transforms(torch.from_numpy(p), t, rest)[1][0, :, :3]
                              .numpy())

    now = frames(pose)
    turn = Rotation.align_vectors(direction[None], (now[end, :, 3] - now[j, :, 3])[None])[0]
    # the world turn of the bone's own rotation D is M D M^T for a rotation M fixed by the
    # bones above it (in each of Anny's local parameterisations): M's columns from three
    # probes
    zero = np.array(pose, dtype=np.float64)
    zero[0, column] = 0.0
    w0 = frames(zero)[j, :, :3]
    columns = []
    for axis in np.eye(3):  # three probes: inherent
        probe = zero.copy()
        probe[0, column] = 0.5 * axis
        columns.append(Rotation.from_matrix(frames(probe)[j, :, :3] @ w0.T).as_rotvec() / 0.5)
    m = np.stack(columns, 1)
    d = Rotation.from_rotvec(pose[0, column]).as_matrix()
    out = zero
    out[0, column] = Rotation.from_matrix(m.T @ turn.as_matrix() @ m @ d).as_rotvec()
    return out


def _arm_start(objective: _Objective, pose: FloatArray, trans: FloatArray,
               rest: tuple[Any, Any], start: tuple[tuple[float, float, float], ...] | None,
               shrug: float | None = None) -> FloatArray:
    """Both arms turned to one of :data:`_ARM_STARTS` (the upper arm, then the forearm),
    within the joint limits, after turning both clavicles so that the shoulder joint lies
    ``shrug`` degrees above the clavicle's head, straight out in the chest's frame (None:
    the clavicles as they are; a start of None: the arms as they are); ``(1, J', 3)``."""
    import torch

    names = objective.body.joint_names
    fitted = [names[j] for j in objective.bones]
    t = torch.from_numpy(np.asarray(trans, dtype=np.float64))
    with torch.no_grad():
        skin = objective.bone_transforms(torch.from_numpy(pose), t, rest)[0]
    # the chest's turn from the rest pose, where the body faces -y with its left arm at +x
    chest = skin[0, names.index("spine01"), :3, :3].numpy()
    out: FloatArray = np.array(pose, dtype=np.float64)
    low, high = objective.low.numpy(), objective.high.numpy()
    turns: list[tuple[str, str, tuple[float, float, float]]] = []
    if shrug is not None:
        up = np.radians(shrug)
        turns.append(("clavicle", "upperarm01", (float(np.cos(up)), 0.0, float(np.sin(up)))))
    if start is not None:
        turns += [(bone, end, d) for (bone, end), d in zip(
            (("upperarm01", "lowerarm01"), ("lowerarm01", "wrist")), start, strict=True)]
    for letter, outward in (("L", 1.0), ("R", -1.0)):
        for bone, end, (o_, f_, u_) in turns:
            column = fitted.index(f"{bone}.{letter}")
            direction = chest @ np.array([outward * o_, -f_, u_])
            out = _turn_bone(objective, out, trans, rest, column,
                             names.index(f"{end}.{letter}"), direction)
            out[0, column] = np.clip(out[0, column], low[column], high[column])
    return out


def _place_arms(objective: _Objective, pose: FloatArray, trans: FloatArray,
                logits: FloatArray, dominant: list[str], iterations: int = ARM_ITERATIONS,
                lr: float = LEARNING_RATE) -> tuple[FloatArray, str, FloatArray]:
    """Move both arms of frame 0 onto the clothing the rest of the body does not explain.

    A clothing vertex is *explained* when its nearest non-arm body vertex lies within 4 cm
    of it (30 cm if it is a leg's: a skirt flares) with a normal that agrees (cosine > 0.3):
    the underside of a forearm resting on the belly, or the inner side of an arm hanging
    beside the torso, faces the torso and is not. The unexplained vertices above mid-thigh
    (the body's hip height less 15 % of its height) are the *targets*. Both arms' clavicle,
    upper arm, forearm and wrist are fitted together by Adam: the mean over the targets of
    ``d^2 / (d^2 + ARM_SIGMA^2)``, d the distance to the nearest vertex of either arm (each
    target goes to whichever arm reaches it: a forearm across the belly puts its hand past
    the body's midline, and a split by side gave that hand to the other arm), plus
    :data:`ARM_BACK` times the same saturating distance from each arm vertex to its nearest
    target (hands weighted as in the objective; without it the arm covers the targets with
    some of its vertices and leaves the rest wherever, often outside the clothing, and the
    outside penalty of the next stage throws it into the torso), plus the joint limits of
    those bones and a uniform pose prior about the objective's centre
    (:data:`~clothlayer.estimation.prior.RELAXED_ARMS`; not the objective's stiffer
    clavicle prior, which keeps the clavicle from absorbing fitting error later: here it
    must reach a shrug; known-truth shirt under a CMU clip 53.8 mm with the stiff prior,
    30.3 without). The torso, legs and root stay where they are.

    The fit runs from every start of :data:`_ARM_STARTS` (both arms turned alike), each
    also with the clavicles lifted to every angle of :data:`ARM_SHRUGS`, and each arm keeps
    the start whose result, combined with the other arm's, scores lowest (the same terms at
    the tighter :data:`ARM_SCORE_SIGMA`): the score separates into each arm's terms but for
    the cover's nearest arm, so every pairing is scored exactly without another fit. From the rest
    pose's A alone a forearm held out in front ends hanging down across the belly, a
    local minimum (known truth, female_elegantsuit01 under CMU clip 131_01). The kept pose
    gets half as many steps again (:data:`ARM_INSIDE`) with a penalty on the arm
    vertices outside the placed clothing (by its nearest vertex and normal, as the
    objective's outside term, hands weighted down).

    Parameters
    ----------
    pose : (1, J', 3) float
        Frame 0's fitted-bone rotation vectors.
    trans : (1, 3) float
    logits : (S,) float
        The shape (fixed here).
    dominant : list of str
        Per body vertex, its dominant bone (:func:`_dominant_bones`).
    iterations : int
        Adam steps from each start.
    lr : float

    Returns
    -------
    pose : (1, J', 3) float64
    log : str
        One line for the job log.
    targets : (n, 3) float64
        The clothing the arms were placed on (empty when there was too little to place them).
    """
    import torch
    from scipy.spatial import cKDTree

    o = objective.options
    side = _arm_sides(dominant)
    with torch.no_grad():
        rest = objective.rest(torch.from_numpy(logits))
        posed = objective.vertices(torch.from_numpy(pose), torch.from_numpy(trans), rest)
        body_n = objective.body_normals(posed)[0].numpy()
    verts = posed[0].numpy()
    cloth = objective.cloth_np[0]
    cloth_n = objective.normals[0].numpy()
    rest_of_body = np.flatnonzero(side == 0)
    dist, idx = cKDTree(verts[rest_of_body]).query(cloth)
    agree = np.einsum("vk,vk->v", cloth_n, body_n[rest_of_body[idx]]) > 0.3
    legs = np.array([n.startswith(("pelvis", "upperleg", "lowerleg")) for n in dominant])
    # near the torso the clothing is tight; over the legs it may be a skirt, explained by
    # the legs as far as it flares (a hand beside a thigh faces it: not explained)
    explained = agree & ((dist < 0.04) | (legs[rest_of_body[idx]] & (dist < 0.3)))
    hips = np.array([n.startswith(("pelvis", "upperleg01")) for n in dominant])
    floor = float(verts[hips, 2].mean() - _ARM_FLOOR * np.ptp(verts[:, 2]))
    chosen = ~explained & (cloth[:, 2] > floor)
    target = cloth[chosen]
    if len(target) < 10:
        return (np.array(pose, dtype=np.float64),
                f"arms: {len(target)} unexplained clothing vertices, left as fitted",
                np.zeros((0, 3)))
    arm_np = np.flatnonzero(side != 0)
    arm = torch.from_numpy(arm_np)
    arm_w = objective.vertex_weight[arm]
    cols = torch.tensor(_arm_columns(objective))
    half = len(_ARM_FITTED)  # the first columns are the left arm's
    goal = torch.from_numpy(target)
    goal_tree = cKDTree(target)
    t = torch.from_numpy(np.asarray(trans, dtype=np.float64))
    low, high = objective.low[cols], objective.high[cols]
    w = WEIGHTS
    sigma2 = ARM_SIGMA**2
    score2 = ARM_SCORE_SIGMA**2
    goal_n = torch.from_numpy(cloth_n[chosen])
    centre = objective.prior_centre[cols]  # the uniform prior's centre: the relaxed arms

    def fit(base: Any, steps: int = iterations, inside: float = 0.0) -> Any:
        """Adam from ``base`` (1, J', 3); the arms' rotations ``(2 * len(_ARM_FITTED), 3)``."""
        q = base[0, cols].clone().requires_grad_(True)
        opt = torch.optim.Adam([q], lr=lr)
        for _ in range(steps):  # Adam steps: inherent
            opt.zero_grad()
            whole = objective.vertices(base.index_copy(1, cols, q[None]), t, rest)[0]
            v = whole[arm]
            v_np = v.detach().numpy()
            d2 = ((goal - v[torch.from_numpy(cKDTree(v_np).query(target)[1])]) ** 2).sum(-1)
            cover = (d2 / (d2 + sigma2)).mean()
            near = torch.from_numpy(goal_tree.query(v_np)[1])
            e2 = ((v - goal[near]) ** 2).sum(-1)
            back = (arm_w * e2 / (e2 + sigma2)).sum() / arm_w.sum()
            loss = (cover + ARM_BACK * back + w["prior"] * ((q - centre) ** 2).sum()
                    + w["limits"] * ((torch.relu(q - high) + torch.relu(low - q)) ** 2).sum())
            if inside > 0:  # as the objective's outside term, against the placed clothing
                signed = ((v - goal[near]) * goal_n[near]).sum(-1)
                n_arm = objective.body_normals(whole[None])[0, arm]
                agree = ((n_arm * goal_n[near]).sum(-1) > 0).to(v.dtype)
                out = torch.relu(signed + o.margin) / 0.01
                loss = loss + inside * (agree * arm_w * out**2).sum() / arm_w.sum()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
        return q.detach()

    def terms(base: Any, q: Any) -> tuple[FloatArray, FloatArray]:
        """Per arm (left, right): the squared distance of every target to that arm's nearest
        vertex ``(2, n)``, and the arm's share of the rest of the loss ``(2,)``."""
        with torch.no_grad():
            v = objective.vertices(base.index_copy(1, cols, q[None]), t, rest)[0].numpy()
            limit = ((torch.relu(q - high) + torch.relu(low - q)) ** 2).sum(-1).numpy()
        prior = ((q - centre) ** 2).sum(-1).numpy()
        cover, rest_of_loss = np.empty((2, len(target))), np.empty(2)
        for k, mark in enumerate((1.0, -1.0)):  # the two arms
            mine = side[arm_np] == mark
            va = v[arm_np[mine]]
            cover[k] = cKDTree(va).query(target)[0] ** 2
            e2 = goal_tree.query(va)[0] ** 2
            wa = arm_w.numpy()[mine]
            lo, hi = k * half, (k + 1) * half
            rest_of_loss[k] = (ARM_BACK * (wa * e2 / (e2 + score2)).sum() / arm_w.sum().item()
                               + w["prior"] * prior[lo:hi].sum() + w["limits"] * limit[lo:hi].sum())
        return cover, rest_of_loss

    base = torch.from_numpy(np.array(pose, dtype=np.float64))
    starts = {(name if shrug is None else f"{name}, shrug {shrug:g} deg"): (start, shrug)
              for shrug in (None, *ARM_SHRUGS) for name, start in _ARM_STARTS.items()}
    fits = []
    for start, shrug in starts.values():  # a few starts: inherent
        begin = base if start is None and shrug is None else torch.from_numpy(
            _arm_start(objective, pose, trans, rest, start, shrug))
        q = fit(begin)
        fits.append((q, *terms(begin, q)))
    q0 = base[0, cols]
    first = terms(base, q0)[0].min(0)
    # every pairing of one start's left arm with one start's right arm, scored at once
    left, right = (np.stack([f[1][k] for f in fits]) for k in (0, 1))  # (starts, n) each
    d2 = np.minimum(left[:, None], right[None])
    cover = (d2 / (d2 + score2)).mean(-1)  # (starts, starts)
    score = (cover + np.array([f[2][0] for f in fits])[:, None]
             + np.array([f[2][1] for f in fits])[None])
    a, b = np.unravel_index(int(np.argmin(score)), score.shape)
    q = torch.cat([fits[a][0][:half], fits[b][0][half:]])
    q = fit(base.index_copy(1, cols, q[None]), iterations // 2, ARM_INSIDE)
    out = base.numpy().copy()
    out[0, cols.numpy()] = q.numpy()
    labels = list(starts)
    cover0 = float((first / (first + score2)).mean())
    line = (f"arms: {len(target)} unexplained clothing vertices, cover {cover0:.3f} -> "
            f"{float(cover[a, b]):.3f}, left arm from {labels[a]}, right from {labels[b]}")
    return out, line, target
