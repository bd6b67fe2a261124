"""Error measures of the paper: mean vertex position error in mm, per frame and per vertex.

Also the colour map of the paper's figures (blue 0 mm -> red >= 50 mm), temporal jitter and
how far clothing sinks into the body.
"""

from __future__ import annotations

import numpy as np

from clothlayer.typed import FloatArray

#: Errors at or above this map to pure red in the paper's figures.
ERROR_COLOR_MAX_MM = 50.0


def vertex_errors_mm(predicted: FloatArray, truth: FloatArray) -> FloatArray:
    """Euclidean error of every vertex of every frame, in millimetres.

    Parameters
    ----------
    predicted, truth : (T, n, 3) float
        Positions in metres.

    Returns
    -------
    (T, n) float64
    """
    return np.linalg.norm(np.asarray(predicted) - np.asarray(truth), axis=-1) * 1000.0


def mean_vertex_error_mm(predicted: FloatArray, truth: FloatArray) -> float:
    """Mean vertex position error over all frames and vertices (Table 1 and 2), mm."""
    return float(vertex_errors_mm(predicted, truth).mean())


def error_report(predicted: FloatArray, truth: FloatArray) -> dict[str, object]:
    """Mean, per-frame and per-vertex errors (mm) as a JSON-ready mapping.

    Parameters
    ----------
    predicted, truth : (T, n, 3) float
    """
    err = vertex_errors_mm(predicted, truth)
    return {
        "mean_mm": float(err.mean()),
        "max_mm": float(err.max()),
        "p95_mm": float(np.percentile(err, 95)),
        "per_frame_mm": err.mean(axis=1).round(4).tolist(),
        "per_vertex_mm": err.mean(axis=0).round(4).tolist(),
    }


def error_colors(errors_mm: FloatArray, max_mm: float = ERROR_COLOR_MAX_MM) -> FloatArray:
    """RGB colours for per-vertex errors: blue at 0 mm to red at ``max_mm`` and above.

    Parameters
    ----------
    errors_mm : (n,) float

    Returns
    -------
    (n, 3) float64 in [0, 1]
    """
    t = np.clip(np.asarray(errors_mm, dtype=np.float64) / max_mm, 0.0, 1.0)
    # blue -> cyan -> green -> yellow -> red, the usual jet-like ramp of the paper's figures
    r = np.clip(1.5 - np.abs(4 * t - 3), 0, 1)
    g = np.clip(1.5 - np.abs(4 * t - 2), 0, 1)
    b = np.clip(1.5 - np.abs(4 * t - 1), 0, 1)
    return np.stack([r, g, b], axis=-1)


def temporal_jitter_mm(vertices: FloatArray) -> float:
    """Mean norm of the second time difference (acceleration per frame²), mm.

    Parameters
    ----------
    vertices : (T, n, 3) float
    """
    v = np.asarray(vertices)
    if len(v) < 3:
        return 0.0
    return float(np.linalg.norm(v[2:] - 2 * v[1:-1] + v[:-2], axis=-1).mean() * 1000.0)
