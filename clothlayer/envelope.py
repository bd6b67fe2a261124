"""The training envelope: what a model's training data spanned, for bounded synthesis.

Synthesis keeps its regression inside the space it learned (:mod:`clothlayer.synthesis.bounds`)
and judges its own output against the training data (:mod:`clothlayer.synthesis.quality`). Both
need figures only the training data has: the range and spread of the PCA coefficients, how fast
the fastest garment vertex moved between two frames, how much the garment jittered, and its edge
lengths. :func:`measure_envelope` takes them at training time; the model stores them (arrays in
its npz, scalars in its manifest). :func:`derived_envelope` is the fallback for a model saved
before they existed: what its PCA can tell (coefficient spread from the singular values), and no
speed, jitter or edge figures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from clothlayer.subspace import OffsetPCA
from clothlayer.typed import FloatArray, IntArray

#: Without stored coefficient ranges, a component's range is taken as this many standard
#: deviations either side of the mean (a Gaussian puts 99.7 % of frames inside 3 sigma).
DERIVED_RANGE_SIGMAS = 3.0
#: Edges whose lengths over every training frame are held at a time by :func:`measure_envelope`
#: (175 frames x 4096 edges: 6 MB).
EDGE_BLOCK = 4096


@dataclass(frozen=True)
class TrainingEnvelope:
    """Figures of the training data that bounded synthesis and its quality report use.

    Attributes
    ----------
    coef_min, coef_max, coef_std : (K,) float64
        Per PCA component, over the training frames.
    edge_lengths : (E,) float64 or None
        Median length over the training frames of every garment edge
        (:func:`clothlayer.simulation.unique_edges` order); the "rest garment" of the stretch
        figures. None for a model saved without it.
    stretch_max : float or None
        The training garment's longest edge over its ``edge_lengths``, any frame (how much the
        training data itself stretches: a synthesized garment is judged against it).
    max_vertex_speed : float or None
        The fastest garment vertex between two consecutive training frames, m/s.
    jitter_mm : float or None
        Mean second difference of the training garment's vertices, mm per frame², at ``fps``.
    fps : float
        Frame rate the jitter refers to (the model's).
    stored : bool
        False when derived from an old model (:func:`derived_envelope`).
    """

    coef_min: FloatArray
    coef_max: FloatArray
    coef_std: FloatArray
    edge_lengths: FloatArray | None = None
    stretch_max: float | None = None
    max_vertex_speed: float | None = None
    jitter_mm: float | None = None
    fps: float = 30.0
    stored: bool = True

    def jitter_at(self, fps: float) -> float | None:
        """Training jitter rescaled to another frame rate (a second difference goes as 1/fps²)."""
        if self.jitter_mm is None:
            return None
        return self.jitter_mm * (self.fps / fps) ** 2

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays for the model's npz (``envelope_*`` keys)."""
        arrays = {"envelope_coef_min": self.coef_min, "envelope_coef_max": self.coef_max,
                  "envelope_coef_std": self.coef_std}
        if self.edge_lengths is not None:
            arrays["envelope_edge_lengths"] = self.edge_lengths
        return arrays

    def to_manifest(self) -> dict[str, Any]:
        """Scalars for the model's manifest (``envelope`` entry)."""
        return {"max_vertex_speed_m_s": self.max_vertex_speed, "jitter_mm": self.jitter_mm,
                "stretch_max": self.stretch_max, "fps": self.fps}

    @classmethod
    def from_saved(cls, arrays: dict[str, np.ndarray], manifest: dict[str, Any]
                   ) -> TrainingEnvelope | None:
        """The stored envelope, or None for a model saved without one."""
        if "envelope_coef_min" not in arrays:
            return None
        scalars = manifest.get("envelope", {})
        speed, jitter = scalars.get("max_vertex_speed_m_s"), scalars.get("jitter_mm")
        stretch = scalars.get("stretch_max")
        return cls(
            coef_min=np.asarray(arrays["envelope_coef_min"], dtype=np.float64),
            coef_max=np.asarray(arrays["envelope_coef_max"], dtype=np.float64),
            coef_std=np.asarray(arrays["envelope_coef_std"], dtype=np.float64),
            edge_lengths=(np.asarray(arrays["envelope_edge_lengths"], dtype=np.float64)
                          if "envelope_edge_lengths" in arrays else None),
            stretch_max=None if stretch is None else float(stretch),
            max_vertex_speed=None if speed is None else float(speed),
            jitter_mm=None if jitter is None else float(jitter),
            fps=float(scalars.get("fps", manifest.get("fps", 30.0))),
        )


def max_vertex_speed(vertices: FloatArray, fps: float) -> float:
    """The fastest vertex between two consecutive frames, m/s (0 for one frame).

    Parameters
    ----------
    vertices : (T, n, 3) float
    fps : float
    """
    v = np.asarray(vertices, dtype=np.float64)
    if len(v) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(v, axis=0), axis=-1).max() * fps)


def measure_envelope(coefficients: FloatArray, clothing: Sequence[FloatArray],
                     fps: Sequence[float], edges: IntArray, model_fps: float
                     ) -> TrainingEnvelope:
    """The envelope of a training set.

    Parameters
    ----------
    coefficients : (N, K) float
        PCA coefficients of the training frames.
    clothing : sequence of (T_i, n, 3) float
        Every training sequence's garment, whole (consecutive frames: speed and jitter need
        them).
    fps : sequence of float
        Their frame rates.
    edges : (E, 2) int
        The garment's edges.
    model_fps : float
        The frame rate the jitter is expressed at.

    Returns
    -------
    TrainingEnvelope
    """
    # the fused kernels: the numpy forms' temporaries held 5x the offset matrix (issue 21)
    from clothlayer.synthesis import kernels

    a = np.asarray(coefficients, dtype=np.float64)
    speed = max(kernels.max_vertex_speed(c, f) for c, f in zip(clothing, fps, strict=True))
    # frames-weighted mean of each sequence's jitter, rescaled to the model's frame rate
    weights = [max(len(c) - 2, 0) for c in clothing]
    jitters = [kernels.temporal_jitter_mm(c) * (f / model_fps) ** 2
               for c, f in zip(clothing, fps, strict=True)]
    jitter = float(np.average(jitters, weights=weights)) if sum(weights) else 0.0
    # every frame's edge lengths would be a (frames, edges) matrix the size of the offset
    # matrix (a skirt has ~3 edges per vertex): taken EDGE_BLOCK edges at a time instead
    edges = np.asarray(edges)
    longest = np.empty(len(edges))
    lengths = np.empty(len(edges))
    for e0 in range(0, len(edges), EDGE_BLOCK):
        block = edges[e0:e0 + EDGE_BLOCK]
        all_lengths = np.concatenate([kernels.edge_lengths(c, block) for c in clothing])
        longest[e0:e0 + len(block)] = all_lengths.max(axis=0)
        lengths[e0:e0 + len(block)] = np.median(all_lengths, axis=0, overwrite_input=True)
    stretch = float((longest / np.maximum(lengths, 1e-12)).max())
    return TrainingEnvelope(coef_min=a.min(axis=0), coef_max=a.max(axis=0),
                            coef_std=a.std(axis=0), edge_lengths=lengths, stretch_max=stretch,
                            max_vertex_speed=speed, jitter_mm=jitter, fps=float(model_fps))


def derived_envelope(pca: OffsetPCA, fps: float) -> TrainingEnvelope:
    """What an old model's PCA says of its training coefficients.

    The coefficients of the training frames are centred (zero mean) with variance
    ``explained_variance_``; their range is taken as ±``DERIVED_RANGE_SIGMAS`` standard
    deviations. Speed, jitter and edge lengths are unknown (None).
    """
    std = np.sqrt(np.asarray(pca.explained_variance_, dtype=np.float64))
    return TrainingEnvelope(coef_min=-DERIVED_RANGE_SIGMAS * std,
                            coef_max=DERIVED_RANGE_SIGMAS * std, coef_std=std, fps=fps,
                            stored=False)
