"""Tracking: frame by frame from the previous frame (:func:`track`), each frame first moved by an
L-BFGS step onto the body carried by the clothing's local rigid motion (:func:`carry_targets`),
then fitted by Adam."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from clothlayer.estimation.objective import WEIGHTS, _adam, _Objective
from clothlayer.estimation.options import EstimationOptions
from clothlayer.typed import FloatArray, IntArray

#: Clothing vertices per body vertex whose rigid motion carries it (the *carry* term, weight
#: ``WEIGHTS["carry"]``): after frame 0's fit every body vertex is moved, frame by frame, by the
#: rigid motion (Kabsch) of its nearest clothing vertices at frame 0, and the later stages pull
#: it towards that target (:func:`carry_targets`); the tracking's L-BFGS step fits the pose to
#: these targets. The capture keeps its vertices on the same fabric, so frame 0's fit travels
#: with the clothing instead of each frame being found again from the last (known-truth report,
#: female_casualsuit01 / 131_01: frame 0 17.4 mm, frames 1.. 33.0 with anchors embedded in the
#: clothing at frame 0 alone, 14.6 / 15.9 with this; the tight sequences under the CMU clips
#: 28.1 -> 22.1 mm).
CARRY_NEIGHBOURS = 12
#: Metres: a body vertex's carry weight falls off as ``exp(-(d / sigma)^2)`` with its distance d
#: to the clothing at frame 0 (a leg under a skirt does not move with it).
CARRY_SIGMA = 0.04
#: Metres: ... and as ``exp(-(r / CARRY_RIGID)^2)`` with the RMS residual r of its neighbours'
#: rigid fit on that frame (fabric that folds or slides carries nothing).
CARRY_RIGID = 0.01
#: L-BFGS steps per tracked frame before the Adam steps, onto the carried body, at the default
#: ``track_iterations`` (in proportion otherwise, :meth:`EstimationOptions.scaled`). The capture
#: keeps the same vertices on the same fabric, so the carried body follows fast limbs that Adam
#: alone loses (FACTS: crane's knee lift).
CARRY_LBFGS_ITERATIONS = 20
#: Adam rate of the tracked frames (and of pose and translation in the key-frame shape fit).
#: After the L-BFGS step a frame is already placed: Adam's first steps move every parameter by
#: about the rate whatever its gradient, so a few steps at the full rate (0.03) add pose jitter.
TRACK_LEARNING_RATE = 0.005


def _carried_targets(carry: tuple[Any, Any], frame: int) -> tuple[IntArray, Any, Any]:
    """The carried body vertices of frame ``frame`` (weight > 0.05), their targets ``(A, 3)``
    and weights (``carry`` as :attr:`_Objective.carry`)."""
    weight = carry[1][frame]
    sel: IntArray = np.flatnonzero(weight.numpy() > 0.05)
    return sel, carry[0][frame][sel], weight[sel]


def _carry_lbfgs(objective: _Objective, vertex: IntArray, target: Any, weight: Any,
                 pose: FloatArray, trans: FloatArray, rest: tuple[Any, Any], iterations: int,
                 ) -> tuple[FloatArray, FloatArray]:
    """L-BFGS of one frame's pose and translation onto targets of some body vertices
    ``vertex`` (``(A, 3)`` and weights ``(A,)``; no nearest queries).

    Only those vertices are skinned, and the pose prior and joint limits are kept.
    """
    import torch

    w = WEIGHTS
    subset = torch.from_numpy(vertex)
    p = torch.tensor(pose[None], dtype=torch.float64, requires_grad=True)
    t = torch.tensor(trans[None], dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([p, t], lr=1.0, max_iter=iterations,
                            line_search_fn="strong_wolfe")

    def closure() -> Any:
        opt.zero_grad()
        verts = objective.vertices(p, t, rest, subset)[0]
        e_anchor = (weight * ((verts - target) ** 2).sum(-1)).sum() / weight.sum() / 0.01**2
        e_prior = (objective.prior[None] * (p - objective.prior_centre) ** 2).sum()
        e_lim = ((torch.relu(p - objective.high) + torch.relu(objective.low - p)) ** 2).sum()
        loss = e_anchor + w["prior"] * e_prior + w["limits"] * e_lim
        loss.backward()  # type: ignore[no-untyped-call]
        return loss

    opt.step(closure)  # type: ignore[no-untyped-call]
    return p.detach().numpy()[0].copy(), t.detach().numpy()[0].copy()


def carry_targets(body0: FloatArray, cloth: FloatArray, neighbours: int, sigma: float,
                  rigid: float, block: int = 16) -> tuple[FloatArray, FloatArray]:
    """Body vertices carried through a tracked clothing sequence by its local rigid motion.

    Each body vertex takes its ``neighbours`` nearest clothing vertices at frame 0; on frame
    k their best rigid motion from frame 0 (Kabsch, a batched 3x3 SVD) moves it.

    Parameters
    ----------
    body0 : (V, 3) float
        The body fitted to frame 0.
    cloth : (T, n, 3) float
        The clothing, the same vertices on every frame.
    neighbours : int
        Clothing vertices per body vertex (at least 3).
    sigma : float
        Metres; weight ``exp(-(d / sigma)^2)`` by the mean distance d to those vertices at
        frame 0.
    rigid : float
        Metres; weight ``exp(-(r / rigid)^2)`` by the RMS residual r of the rigid fit.
    block : int
        Frames per vectorised block (memory: ``block * V * neighbours * 3`` floats).

    Returns
    -------
    targets : (T, V, 3) float
        Frame 0's targets are ``body0`` itself.
    weight : (T, V) float
    """
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(cloth[0]).query(body0, k=max(neighbours, 3))
    p = cloth[0][idx]  # (V, K, 3)
    cp = p.mean(1)
    p_c = p - cp[:, None]
    base = np.exp(-((dist.mean(1) / sigma) ** 2))
    n_t = len(cloth)
    targets = np.empty((n_t, len(body0), 3))
    weight = np.empty((n_t, len(body0)))
    for start in range(0, n_t, block):  # blocks of frames, for memory
        q = cloth[start:start + block][:, idx]  # (B, V, K, 3)
        cq = q.mean(2)
        q_c = q - cq[:, :, None]
        h = np.einsum("vki,bvkj->bvij", p_c, q_c)
        u, _, vt = np.linalg.svd(h)
        # R = V diag(1, 1, det(V U^T)) U^T maps frame 0's centred points onto frame k's
        flip = np.sign(np.linalg.det(u) * np.linalg.det(vt))
        vt[..., 2, :] *= flip[..., None]
        rot = np.einsum("bvji,bvkj->bvik", vt, u)
        moved = np.einsum("bvij,vkj->bvki", rot, p_c)
        resid = np.sqrt(((moved - q_c) ** 2).sum(-1).mean(-1))  # (B, V)
        targets[start:start + block] = np.einsum("bvij,vj->bvi", rot, body0 - cp) + cq
        weight[start:start + block] = base * np.exp(-((resid / rigid) ** 2))
    return targets, weight


def track(objective: _Objective, cloth: FloatArray, centre: FloatArray,
          pose0: FloatArray, trans0: FloatArray, trans: FloatArray, logits: FloatArray,
          o: EstimationOptions, say: Callable[[str], None]) -> tuple[FloatArray, float]:
    """Track every frame after frame 0, each from the previous one (constant-velocity start).

    Sets ``objective.carry``.

    Parameters
    ----------
    cloth : (T, n, 3) float
        The clothing.
    centre : (T, 2) float
        The clothing's horizontal centre per frame.
    pose0 : (1, J', 3) float
        Frame 0's fitted-bone rotation vectors.
    trans0 : (1, 3) float
        Frame 0's translation.
    trans : (T, 3) float
        Root translations, overwritten in place from frame 0 on.
    logits : (S,) float
        The shape (fixed here).
    say : callable
        Receives progress lines.

    Returns
    -------
    pose : (T, J', 3) float64
    seconds_per_frame : float
    """
    import torch

    obj = objective
    n_t = len(cloth)
    pose_all = np.zeros((n_t, len(obj.bones), 3))
    pose_all[0] = pose0[0]
    trans[0] = trans0[0]
    track_start = time.perf_counter()
    with torch.no_grad():
        rest_fixed = obj.rest(torch.from_numpy(logits))
        v0 = obj.vertices(torch.from_numpy(pose0), torch.from_numpy(trans0),
                          rest_fixed)[0].numpy()
    # the L-BFGS step's targets of a frame: the carried body
    goal, cw = carry_targets(v0, cloth, CARRY_NEIGHBOURS, CARRY_SIGMA, CARRY_RIGID)
    carry = (torch.from_numpy(goal), torch.from_numpy(cw))
    obj.carry = carry
    say(f"tracking: the body carried by the clothing's local motion, mean weight "
        f"{cw[1:].mean() if n_t > 1 else cw.mean():.2f}")
    for k in range(1, n_t):
        guess_p = pose_all[k - 1] + (pose_all[k - 1] - pose_all[k - 2] if k >= 2 else 0.0)
        move = centre[k] - centre[k - 1]
        guess_t = trans[k - 1] + np.array([move[0], move[1], 0.0])
        guess_p, guess_t = _carry_lbfgs(obj, *_carried_targets(carry, k), guess_p, guess_t,
                                        rest_fixed,
                                        o.scaled(CARRY_LBFGS_ITERATIONS, "track_iterations"))
        before = (pose_all[max(k - 2, 0):k], trans[max(k - 2, 0):k]) if k >= 2 else None
        p, t, _, _ = _adam(obj, np.array([k]), guess_p[None], guess_t[None], logits,
                           o.track_iterations, fit_shape=False,
                           lr=TRACK_LEARNING_RATE, fixed_before=before)
        pose_all[k], trans[k] = p[0], t[0]
        if k % 25 == 0:
            say(f"tracking: frame {k}, {time.perf_counter() - track_start:.0f} s")
    return pose_all, (time.perf_counter() - track_start) / max(n_t - 1, 1)
