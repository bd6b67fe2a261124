"""Bounded extrapolation: the regression stays inside the space it learned.

An MLP extrapolates without limit: driven by a motion outside its training (a mocap clip for a
model trained on walks) it returned PCA coefficients many times the training range, garment
vertices that jumped 0.74 m from one frame to the next (issue 20). Three bounds keep it in:

1. **Inputs** (γ): every column saturates at its training range (``model.input_ranges``, with
   the range warnings' tolerance as softness; :func:`soft_clamp`: the identity inside the
   range, C¹ at its edges, never further than the softness beyond it), so the network is only
   ever evaluated where it saw data, or just beyond. The range warnings are still computed on
   the raw inputs.
2. **Distance**: a column-by-column saturation misses frames whose columns are each in range
   but combined as in no training frame. The network's departure from the training mean
   coefficients (the quasi-static layer: the mean offsets on every frame) is scaled by
   :meth:`ClothingRegressor.support`: 1 while the raw inputs' Mahalanobis distance from the
   training inputs is within that of the unseen validation sequences, (reference/distance)²
   beyond, so the synthesis falls back to the quasi-static layer as the motion leaves what
   the network was trained and validated on.
3. **Coefficients**: every predicted PCA coefficient saturates at the range of the training
   frames' coefficients (``COEFFICIENT_SOFTNESS`` of the range as softness), so the offsets
   stay inside the box of offsets the training set spanned.

Models saved before the coefficient ranges were stored fall back to ±3 standard deviations from
the PCA's singular values (:func:`clothlayer.envelope.derived_envelope`); models saved before the
distance was stored get a support of 1. ``extrapolation="free"`` turns all three off.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from clothlayer.constants import COEFFICIENT_SOFTNESS
from clothlayer.envelope import TrainingEnvelope
from clothlayer.errors import ValidationError
from clothlayer.model import ClothingModel
from clothlayer.typed import FloatArray

Extrapolation = Literal["bounded", "free"]
EXTRAPOLATION_MODES: tuple[str, ...] = ("bounded", "free")

#: A softness below this is a hard clamp (a column constant in training).
_MIN_SOFTNESS = 1e-12


def soft_clamp(x: FloatArray, lo: FloatArray, hi: FloatArray, softness: FloatArray
               ) -> FloatArray:
    """Identity on ``[lo, hi]``; beyond, ``lo + s·tanh((x − lo)/s)`` (and likewise above).

    Continuous with its first derivative at the edges, monotone, and never outside
    ``[lo − s, hi + s]``.

    Parameters
    ----------
    x : (..., P) float
    lo, hi, softness : (P,) float
        Broadcast against the last axis of ``x``.

    Returns
    -------
    (..., P) float64
    """
    x = np.asarray(x, dtype=np.float64)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    s = np.maximum(np.asarray(softness, dtype=np.float64), _MIN_SOFTNESS)
    out = np.where(x < lo, lo + s * np.tanh((x - lo) / s), x)
    return np.asarray(np.where(x > hi, hi + s * np.tanh((x - hi) / s), out))


def input_bounds(model: ClothingModel) -> tuple[FloatArray, FloatArray]:
    """Training range of every input column, ``(lo (P,), hi (P,))``."""
    ranges = np.array([model.input_ranges[name] for name in model.input_columns],
                      dtype=np.float64).reshape(-1, 2)
    return ranges[:, 0], ranges[:, 1]


def bound_inputs(model: ClothingModel, inputs: FloatArray, tolerance: float) -> FloatArray:
    """γ saturated at the training range, softness ``tolerance`` of each column's range.

    Parameters
    ----------
    inputs : (T, P) float
    tolerance : float
        Share of a column's range (the range warnings' tolerance).

    Returns
    -------
    (T, P) float64
    """
    lo, hi = input_bounds(model)
    return soft_clamp(inputs, lo, hi, tolerance * (hi - lo))


def bound_coefficients(envelope: TrainingEnvelope, coefficients: FloatArray) -> FloatArray:
    """PCA coefficients saturated at the training frames' range.

    Parameters
    ----------
    coefficients : (T, K) float

    Returns
    -------
    (T, K) float64
    """
    lo, hi = envelope.coef_min, envelope.coef_max
    return soft_clamp(coefficients, lo, hi, COEFFICIENT_SOFTNESS * (hi - lo))


def predict_coefficients(model: ClothingModel, inputs: FloatArray, extrapolation: str,
                         tolerance: float) -> FloatArray:
    """The regression, bounded or free.

    Parameters
    ----------
    inputs : (T, P) float
        Raw γ.
    extrapolation : {"bounded", "free"}
    tolerance : float
        Input softness as a share of each column's range.

    Returns
    -------
    (T, K) float64
    """
    if extrapolation not in EXTRAPOLATION_MODES:
        raise ValidationError(f"extrapolation must be one of {list(EXTRAPOLATION_MODES)}",
                              field="extrapolation", value=extrapolation)
    if extrapolation == "free":
        return np.asarray(model.regressor.predict(inputs), dtype=np.float64)
    reg = model.regressor
    coefficients = reg.predict(bound_inputs(model, inputs, tolerance))
    # the network's departure from the training mean (the quasi-static layer), scaled by how
    # far the raw inputs sit from the training distribution
    support = reg.support(inputs)[:, None]
    coefficients = reg.y_mean_ + support * (coefficients - reg.y_mean_)
    return bound_coefficients(model.training_envelope(), coefficients)
