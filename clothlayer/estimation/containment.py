"""Containment: the chunks whose worst frame still pokes out of the clothing are refitted with a
stronger outside penalty, and the temporal term as much stronger
(:data:`CONTAIN_TEMPORAL_SCALE`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from clothlayer.estimation.objective import _Objective
from clothlayer.estimation.smoothing import CHUNK_FRAMES, refit_chunks
from clothlayer.typed import FloatArray

#: Adam steps of each containment refit at the default ``refine_iterations`` (in proportion
#: otherwise, :meth:`EstimationOptions.scaled`): after smoothing, every chunk holding a frame with
#: more than :data:`CONTAIN_TARGET` of its body outside is refitted with the outside penalty
#: :data:`CONTAIN_SCALE` times stronger (the temporal term kept), for up to :data:`CONTAIN_ROUNDS`
#: rounds. Tracking drifts a little over a sequence (the head and the feet under a skirt); this
#: pulls the worst frames back in.
CONTAIN_ITERATIONS = 40
#: Fraction of non-hand body vertices more than 5 mm outside that triggers the pass.
CONTAIN_TARGET = 0.01
#: Multiplier of the outside penalty's weight during the pass.
CONTAIN_SCALE = 4.0
#: Rounds of the pass at most.
CONTAIN_ROUNDS = 2
#: Multiplier of the temporal term's weight during the pass. At 1 the pass weighs the outside
#: penalty :data:`CONTAIN_SCALE` times as much against an unchanged smoothness term, and each
#: frame of a refitted chunk moves on its own again: on crane the pass refitted every chunk and
#: undid most of the low-pass (``EstimationOptions.lowpass_frames``). At ``CONTAIN_SCALE`` the
#: two keep their balance.
CONTAIN_TEMPORAL_SCALE = 4.0

#: The posed body ``(T, V, 3)``, and per frame its fraction outside ``(T,)`` and furthest
#: poke-out in mm ``(T,)``, of the current poses.
Report = Callable[[], tuple[FloatArray, FloatArray, FloatArray]]


def contain(objective: _Objective, pose: FloatArray, trans: FloatArray, logits: FloatArray,
            report: Report, say: Callable[[str], None],
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Up to :data:`CONTAIN_ROUNDS` rounds of refitting the chunks whose worst frame has more
    than :data:`CONTAIN_TARGET` of its body outside.

    Parameters
    ----------
    pose : (T, J', 3) float
        Fitted-bone rotation vectors, updated in place.
    trans : (T, 3) float
        Root translations, updated in place.
    logits : (S,) float
        The shape (fixed here).
    report : callable
        Measures the current ``pose`` and ``trans``.
    say : callable
        Receives one line per round.

    Returns
    -------
    vertices : (T, V, 3) float64
    outside_fraction : (T,) float64
    outside_max_mm : (T,) float64
        ``report()`` of the result.
    """
    obj = objective
    verts, frac, worst = report()
    for round_ in range(CONTAIN_ROUNDS):
        starts = sorted({int(k) // CHUNK_FRAMES * CHUNK_FRAMES
                         for k in np.flatnonzero(frac > CONTAIN_TARGET)})
        if not starts:
            break
        obj.outside_scale = CONTAIN_SCALE
        obj.temporal_scale = CONTAIN_TEMPORAL_SCALE
        refit_chunks(obj, pose, trans, logits, starts,
                     obj.options.scaled(CONTAIN_ITERATIONS, "refine_iterations"))
        obj.outside_scale = obj.temporal_scale = 1.0
        worst_before = float(frac.max())
        verts, frac, worst = report()
        say(f"containment: round {round_ + 1}, {len(starts)} chunk(s), worst frame "
            f"{100 * worst_before:.2f} % -> {100 * frac.max():.2f} % outside")
    return verts, frac, worst
