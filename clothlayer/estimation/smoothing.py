"""Smoothing: Adam refits of chunks of consecutive frames with the temporal term joining each to
the two frames before it (:func:`refit_chunks`; the whole-sequence pass and the containment's
refits), and the low-pass of pose and translation (:func:`lowpass`)."""

from __future__ import annotations

import numpy as np

from clothlayer.estimation.objective import _adam, _Objective
from clothlayer.features import moving_average
from clothlayer.typed import FloatArray

#: Frames per chunk of the smoothing pass and of the containment's refits (about a second of
#: capture): each chunk is one Adam batch, joined to the two frames before it by the temporal
#: term.
CHUNK_FRAMES = 24
#: Adam rate of the smoothing pass: the frames are already tracked, and Adam moves every
#: parameter by about its rate per step (it was half of ``LEARNING_RATE``, 0.015, until the
#: crane and known-truth reports' 0.01 became the one protocol, 928cf02).
SMOOTH_LEARNING_RATE = 0.01


def refit_chunks(objective: _Objective, pose: FloatArray, trans: FloatArray,
                 logits: FloatArray, starts: list[int], iterations: int) -> float:
    """Adam over the chunks of :data:`CHUNK_FRAMES` frames starting at ``starts``, the temporal term
    joining each to the two frames before it.

    Parameters
    ----------
    pose : (T, J', 3) float
        Fitted-bone rotation vectors, updated in place.
    trans : (T, 3) float
        Root translations, updated in place.
    logits : (S,) float
        The shape (fixed here).
    starts : list of int
        First frame of each chunk refitted.
    iterations : int
        Adam steps per chunk.

    Returns
    -------
    float
        The last chunk's loss (NaN when ``starts`` is empty).
    """
    n_t = len(pose)
    last = float("nan")
    for start in starts:
        frames = np.arange(start, min(start + CHUNK_FRAMES, n_t))
        before = (pose[max(start - 2, 0):start], trans[max(start - 2, 0):start]) \
            if start >= 2 else None
        p, t, _, last = _adam(objective, frames, pose[frames], trans[frames], logits,
                              iterations, fit_shape=False,
                              lr=SMOOTH_LEARNING_RATE,
                              fixed_before=before)
        pose[frames], trans[frames] = p, t
    return last


def lowpass(pose: FloatArray, trans: FloatArray, frames: int) -> None:
    """Average pose ``(T, J', 3)`` and translation ``(T, 3)`` over ``frames`` frames, in place:
    what the per-frame fits still disagree on is jitter (crane: the body's mean second
    difference 1.5 times the clothing's)."""
    pose[:] = moving_average(pose, frames)
    trans[:] = moving_average(trans, frames)
