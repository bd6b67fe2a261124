"""Containment: the chunks whose worst frame still pokes out of the clothing are refitted with a
stronger outside penalty, and the temporal term as much stronger (``contain_temporal_scale``)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from clothlayer.estimation.objective import _Objective
from clothlayer.estimation.options import EstimationOptions
from clothlayer.estimation.smoothing import refit_chunks
from clothlayer.typed import FloatArray

#: The posed body ``(T, V, 3)``, and per frame its fraction outside ``(T,)`` and furthest
#: poke-out in mm ``(T,)``, of the current poses.
Report = Callable[[], tuple[FloatArray, FloatArray, FloatArray]]


def contain(objective: _Objective, pose: FloatArray, trans: FloatArray, logits: FloatArray,
            o: EstimationOptions, report: Report, say: Callable[[str], None],
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Up to ``contain_rounds`` rounds of refitting the chunks whose worst frame has more than
    ``contain_target`` of its body outside.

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
    for round_ in range(o.contain_rounds if o.contain_iterations > 0 else 0):
        starts = sorted({int(k) // o.chunk * o.chunk
                         for k in np.flatnonzero(frac > o.contain_target)})
        if not starts:
            break
        obj.outside_scale = o.contain_scale
        obj.temporal_scale = o.contain_temporal_scale
        refit_chunks(obj, pose, trans, logits, starts, o.contain_iterations, o)
        obj.outside_scale = obj.temporal_scale = 1.0
        worst_before = float(frac.max())
        verts, frac, worst = report()
        say(f"containment: round {round_ + 1}, {len(starts)} chunk(s), worst frame "
            f"{100 * worst_before:.2f} % -> {100 * frac.max():.2f} % outside")
    return verts, frac, worst
