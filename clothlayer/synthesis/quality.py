"""The quality report every synthesized sequence carries, and its verdict.

Five measures, each against a limit named in :mod:`clothlayer.constants`:

- **penetration**: the deepest garment vertex inside the body (mm) and the share of vertices
  more than ``PENETRATION_COUNT_MM`` inside (over all frames, and on the worst frame);
- **edge stretch**: garment edge lengths over the training garment's (the per-edge median over
  the training frames, :class:`~clothlayer.envelope.TrainingEnvelope`), min / mean / max,
  judged against the largest of issue 20's 1.5x, the training data's own maximum and the
  mean garment's carried through the same frames (a skinned or simulated skirt stretches some
  edges between the legs well past 1.5x their median: the procedural walks 2.1-2.7x, and more
  under a motion that spreads the legs further);
- **jitter**: mean second difference of the vertices (mm per frame²,
  :func:`~clothlayer.metrics.temporal_jitter_mm`, measured here by the fused kernels of
  :mod:`clothlayer.synthesis.kernels`, as are stretch and speed) against the training data's
  at the same frame rate, or against the motion's own where that is larger (the mean garment
  carried by the body through the same frames: a CMU clip's body accelerates 2.8x as much as
  the training walks, and a garment on it cannot be smoother than that);
- **speed**: the fastest vertex between two frames against the training data's fastest;
- **inputs out of range**: per γ column, the share of frames beyond the training range (with the
  range warnings' tolerance).

The verdict is ``poor`` if any measure passes its poor limit, ``warning`` if any passes its
warning limit (or the inputs left the training range), ``ok`` otherwise; ``reasons`` names
each. A model saved before the training figures were stored has no jitter or speed to compare
against (``None`` in the report, said in the reasons) and its stretch is measured against the
garment with the mean offsets in the synthesized poses (per-edge median over the frames).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from clothlayer.constants import (
    JITTER_POOR,
    JITTER_WARNING,
    PENETRATION_COUNT_MM,
    SPEED_POOR,
    STRETCH_OVER_TRAINING_POOR,
    STRETCH_POOR,
    STRETCH_WARNING,
)
from clothlayer.envelope import TrainingEnvelope
from clothlayer.simulation import unique_edges
from clothlayer.synthesis.kernels import max_vertex_speed, stretch_stats, temporal_jitter_mm
from clothlayer.typed import BoolArray, FloatArray, IntArray

Verdict = str  # "ok", "warning" or "poor"
_RANK = {"ok": 0, "warning": 1, "poor": 2}


@dataclass(frozen=True)
class QualityReport:
    """How far a synthesized sequence can be trusted.

    Attributes
    ----------
    penetration_max_mm : float
        Deepest garment vertex inside the body, any frame.
    penetration_share : float
        Share of garment vertices (all frames) more than ``PENETRATION_COUNT_MM`` inside.
    penetration_share_worst_frame : float
        The same share on the worst frame.
    stretch_min, stretch_mean, stretch_max : float
        Edge length over the training garment's.
    training_stretch_max : float or None
        The training data's own ``stretch_max``.
    motion_stretch_max : float
        The mean garment's carried by the body through the same frames.
    jitter_mm : float
        Mean second difference of the vertices, mm per frame².
    training_jitter_mm : float or None
        The training data's, at the synthesis frame rate.
    motion_jitter_mm : float
        The mean garment's carried by the body through the same frames (what the motion alone
        gives).
    max_vertex_speed : float
        Fastest vertex between two frames, m/s.
    training_max_vertex_speed : float or None
    inputs_out_of_range : dict of str to float
        Per γ column that left its training range, the share of frames it did.
    frames_out_of_range : float
        Share of frames on which any column did.
    resolved_max_mm : float or None
        Deepest vertex inside the body before the collision pass (None: the pass was off).
    resolved_share : float
        Share of garment vertices (all frames) the collision pass found inside and moved out.
    verdict : {"ok", "warning", "poor"}
    reasons : list of str
    """

    penetration_max_mm: float
    penetration_share: float
    penetration_share_worst_frame: float
    stretch_min: float
    stretch_mean: float
    stretch_max: float
    training_stretch_max: float | None
    motion_stretch_max: float
    jitter_mm: float
    training_jitter_mm: float | None
    motion_jitter_mm: float
    max_vertex_speed: float
    training_max_vertex_speed: float | None
    inputs_out_of_range: dict[str, float] = field(default_factory=dict)
    frames_out_of_range: float = 0.0
    resolved_max_mm: float | None = None
    resolved_share: float = 0.0
    verdict: Verdict = "ok"
    reasons: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready data."""
        return asdict(self)


def outside_range(inputs: FloatArray, columns: list[str], ranges: dict[str, list[float]],
                  tolerance: float) -> BoolArray:
    """Which values of γ lie beyond their column's training range.

    Parameters
    ----------
    inputs : (T, P) float
    columns : list of str
        Column names, in order.
    ranges : dict
        ``column -> [min, max]``.
    tolerance : float
        Share of a column's range a value may pass before it counts.

    Returns
    -------
    (T, P) bool
    """
    x = np.asarray(inputs, dtype=np.float64)
    bounds = np.array([ranges[c] for c in columns], dtype=np.float64).reshape(-1, 2)
    slack = tolerance * np.maximum(bounds[:, 1] - bounds[:, 0], 1e-9)
    return np.asarray((x < bounds[:, 0] - slack) | (x > bounds[:, 1] + slack))


def out_of_range(outside: BoolArray, columns: list[str]) -> tuple[dict[str, float], float]:
    """Per column, the share of frames beyond the training range.

    Parameters
    ----------
    outside : (T, P) bool
        :func:`outside_range`.
    columns : list of str

    Returns
    -------
    per_column : dict of str to float
        Only the columns that left the range.
    frames : float
        Share of frames with any column outside.
    """
    if len(outside) == 0:
        return {}, 0.0
    share = outside.mean(axis=0)
    per_column = {c: float(s) for c, s in zip(columns, share, strict=True) if s > 0}
    return per_column, float(outside.any(axis=1).mean())


def _against_training(value: float, trained: float | None, warning: float, poor: float,
                      said: str, unknown: str) -> list[tuple[Verdict, str]]:
    """A measure over the training data's: poor above ``poor`` times, warning above
    ``warning`` times (``said`` formats the ratio)."""
    if trained is None:
        return [("ok", unknown)]
    ratio = value / trained if trained > 0 else 0.0
    if ratio > poor:
        return [("poor", said.format(ratio))]
    if ratio > warning:
        return [("warning", said.format(ratio))]
    return []


def _judge(report: dict[str, Any], envelope: TrainingEnvelope) -> tuple[Verdict, list[str]]:
    checks: list[tuple[Verdict, str]] = []
    depth = report["penetration_max_mm"]
    if depth > PENETRATION_COUNT_MM:
        checks.append(("poor", f"garment up to {depth:.1f} mm inside the body "
                               f"({100 * report['penetration_share']:.2f} % of vertices deeper "
                               f"than {PENETRATION_COUNT_MM:g} mm)"))
    stretch = report["stretch_max"]
    trained = max(report["training_stretch_max"] or 0.0, report["motion_stretch_max"])
    poor = max(STRETCH_POOR, STRETCH_OVER_TRAINING_POOR * trained)
    warn = max(STRETCH_WARNING, trained)
    if stretch > poor:
        checks.append(("poor", f"an edge stretched {stretch:.2f}x (limit {poor:.2f}x)"))
    elif stretch > warn:
        checks.append(("warning", f"an edge stretched {stretch:.2f}x (over {warn:.2f}x)"))
    train_jitter = report["training_jitter_mm"]
    if train_jitter is not None and report["motion_jitter_mm"] > train_jitter:
        checks += _against_training(report["jitter_mm"], report["motion_jitter_mm"],
                                    JITTER_WARNING, JITTER_POOR,
                                    "jitter {:.2f}x the motion's own (itself over the training "
                                    "data's)", "")
    else:
        checks += _against_training(report["jitter_mm"], train_jitter, JITTER_WARNING,
                                    JITTER_POOR, "jitter {:.2f}x the training data's",
                                    "no training jitter stored (model saved before it was)")
    checks += _against_training(report["max_vertex_speed"], report["training_max_vertex_speed"],
                                1.0, SPEED_POOR, "a vertex moves {:.2f}x faster than any in "
                                "training", "no training speed stored (model saved before it was)")
    if report["inputs_out_of_range"]:
        names = ", ".join(f"{name} ({100 * share:.0f} %)"
                          for name, share in sorted(report["inputs_out_of_range"].items(),
                                                    key=lambda kv: -kv[1]))
        checks.append(("warning", f"inputs outside the training range on "
                                  f"{100 * report['frames_out_of_range']:.0f} % of frames: "
                                  f"{names}"))
    verdict = max((level for level, _ in checks), key=_RANK.__getitem__, default="ok")
    if not envelope.stored:
        checks.append(("ok", "coefficient bounds derived from the PCA (model saved before "
                             "the training envelope was stored)"))
    return verdict, [reason for _, reason in checks]


def quality_report(clothing: FloatArray, faces: IntArray, depth_mm: FloatArray, fps: float,
                   envelope: TrainingEnvelope, reference_lengths: FloatArray,
                   carried: FloatArray,
                   inputs_out_of_range: dict[str, float], frames_out_of_range: float,
                   resolved_depth_mm: FloatArray | None = None,
                   edges: IntArray | None = None) -> QualityReport:
    """Measure a synthesized garment and give the verdict.

    Parameters
    ----------
    clothing : (T, n, 3) float
        The synthesized garment.
    faces : (F, 3) int
    depth_mm : (T, n) float
        How deep each vertex is inside the body (0 outside).
    fps : float
    envelope : TrainingEnvelope
    reference_lengths : (E,) float
        The training garment's edge lengths (:func:`clothlayer.simulation.unique_edges` order).
    carried : (T, n, 3) float
        The mean garment carried by the body through the same frames (what the motion alone
        does to it).
    inputs_out_of_range : dict of str to float
    frames_out_of_range : float
        From :func:`out_of_range`.
    resolved_depth_mm : (T, n) float, optional
        Depths before the collision pass, when it ran.
    edges : (E, 2) int, optional
        ``unique_edges(faces)``, when the caller has it.

    Returns
    -------
    QualityReport
    """
    v = np.asarray(clothing, dtype=np.float64)
    edges = unique_edges(faces) if edges is None else edges
    lengths = np.maximum(reference_lengths, 1e-12)
    stretch = stretch_stats(v, edges, lengths)
    counted = np.asarray(depth_mm) > PENETRATION_COUNT_MM
    values: dict[str, Any] = {
        "penetration_max_mm": float(np.max(depth_mm)) if np.size(depth_mm) else 0.0,
        "penetration_share": float(counted.mean()),
        "penetration_share_worst_frame": float(counted.mean(axis=1).max()),
        "stretch_min": float(stretch[:, 0].min()), "stretch_mean": float(stretch[:, 1].mean()),
        "stretch_max": float(stretch[:, 2].max()), "training_stretch_max": envelope.stretch_max,
        "motion_stretch_max": float(stretch_stats(np.asarray(carried), edges, lengths)[:, 2].max()),
        "jitter_mm": temporal_jitter_mm(v), "training_jitter_mm": envelope.jitter_at(fps),
        "motion_jitter_mm": temporal_jitter_mm(carried),
        "max_vertex_speed": max_vertex_speed(v, fps),
        "training_max_vertex_speed": envelope.max_vertex_speed,
        "inputs_out_of_range": dict(inputs_out_of_range),
        "frames_out_of_range": float(frames_out_of_range),
        "resolved_max_mm": (None if resolved_depth_mm is None
                            else float(np.max(resolved_depth_mm))),
        "resolved_share": (0.0 if resolved_depth_mm is None
                           else float((np.asarray(resolved_depth_mm) > 0).mean())),
    }
    verdict, reasons = _judge(values, envelope)
    return QualityReport(**values, verdict=verdict, reasons=reasons)
