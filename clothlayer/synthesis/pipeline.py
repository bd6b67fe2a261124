"""From a trained model to a new clothing sequence (paper §5).

New body shape, new motion and new semantic parameters -> γ per frame -> PCA coefficients
(regression, bounded to the training data: :mod:`.bounds`) -> offsets -> added to the new
body's associated rest vertices -> reposed with the blended transforms of the new pose (Eq. 3–4
inverted) -> garment vertices inside the body moved out (:mod:`.collision`) -> measured
(:mod:`.quality`). Every step is batched over frames.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import sparse

from clothlayer.body.anny_model import load_body_model
from clothlayer.errors import ValidationError
from clothlayer.model import ClothingModel
from clothlayer.sequence import MeshSequence
from clothlayer.simulation import unique_edges
from clothlayer.synthesis import posing
from clothlayer.synthesis.bounds import Extrapolation, predict_coefficients
from clothlayer.synthesis.collision import BodySurface, garment_adjacency, push_out
from clothlayer.synthesis.kernels import edge_lengths
from clothlayer.synthesis.quality import (
    QualityReport,
    out_of_range,
    outside_range,
    quality_report,
)
from clothlayer.training import model_inputs
from clothlayer.typed import BoolArray, FloatArray, IntArray

#: A column may leave its training range by this share of the range before a warning.
RANGE_TOLERANCE = 0.05


@dataclass(frozen=True)
class SynthesisResult:
    """A synthesized sequence.

    Attributes
    ----------
    clothing : MeshSequence
        The garment, ``(T, n_C, 3)``, on the model's topology (with its UVs).
    body : MeshSequence or None
        The body, when asked for.
    warnings : list of str
        Inputs that left the range seen in training, by name.
    coefficients : (T, K) float64
        The PCA coefficients used (bounded, unless ``extrapolation="free"``).
    quality : QualityReport or None
        Penetration, stretch, jitter, speed, inputs out of range and the verdict.
    """

    clothing: MeshSequence
    body: MeshSequence | None
    warnings: list[str] = field(default_factory=list)
    coefficients: FloatArray | None = None
    quality: QualityReport | None = None


def _components32(model: ClothingModel) -> FloatArray:
    """The PCA components as float32 ``(k, 3 n_C)`` with their coordinates ahead of their
    vertices (:func:`~clothlayer.synthesis.posing.coordinates_first`: the decode is then laid
    out ``(T, 3, n_C)`` as the skinning products want it), cached on the model: the decode's
    rounding (~1e-7 of an offset of a few cm) is far below the 0.1 mm the synthesis keeps."""
    cached = getattr(model, "_components32", None)
    if cached is None or cached[0] is not model.pca.components_:
        comps = model.pca.components_
        cached = (comps, posing.coordinates_first(comps.astype(np.float32)))
        model._components32 = cached  # type: ignore[attr-defined]
    return cached[1]


def _topology(model: ClothingModel) -> tuple[IntArray, sparse.csr_matrix]:
    """The garment's edges and vertex adjacency, cached on the model (the inside test, the
    push and the quality report each need them; 30-80 ms to build for 10k vertices)."""
    cached = getattr(model, "_topology", None)
    if cached is None or cached[0] is not model.faces:
        cached = (model.faces, unique_edges(model.faces),
                  garment_adjacency(model.faces, model.n_vertices))
        model._topology = cached  # type: ignore[attr-defined]
    return cached[1], cached[2]


def range_warnings(model: ClothingModel, inputs: FloatArray,
                   outside: BoolArray | None = None) -> list[str]:
    """Name every input column whose values leave the training range.

    Parameters
    ----------
    inputs : (T, P) float
        γ per frame, in the model's column order.
    outside : (T, P) bool, optional
        :func:`~clothlayer.synthesis.quality.outside_range` of ``inputs``, if known.
    """
    if outside is None:
        outside = outside_range(inputs, model.input_columns, model.input_ranges,
                                RANGE_TOLERANCE)
    out = []
    for col in np.flatnonzero(outside.any(axis=0)):
        name = model.input_columns[col]
        lo, hi = model.input_ranges[name]
        values = inputs[:, col]
        out.append(
            f"{name} leaves the training range [{lo:.4g}, {hi:.4g}] on "
            f"{int(outside[:, col].sum())} of {len(values)} frames (seen {values.min():.4g} to "
            f"{values.max():.4g})"
        )
    return out


def synthesize(
    model: ClothingModel,
    *,
    pose: FloatArray,
    translation: FloatArray,
    shape: Mapping[str, float] | None = None,
    parameters: Mapping[str, Any] | None = None,
    fps: float = 30.0,
    include_body: bool = False,
    extrapolation: Extrapolation = "bounded",
    resolve_collisions: bool = True,
) -> SynthesisResult:
    """Synthesize the garment for a body shape, a motion and semantic parameters.

    Parameters
    ----------
    model : ClothingModel
    pose : (T, J, 3) float
        Local joint rotations (rotation vectors) of the model's body.
    translation : (T, 3) float
        Root translation, metres.
    shape : mapping, optional
        Body shape parameters (Anny phenotypes); missing ones are neutral.
    parameters : mapping, optional
        Per-sequence semantic parameters, by the names the model was trained with.
    fps : float
        Frame rate of the motion (speeds depend on it).
    include_body : bool
        Also return the posed body.
    extrapolation : {"bounded", "free"}
        ``"bounded"`` saturates the inputs and the predicted coefficients softly at their
        training ranges (:mod:`clothlayer.synthesis.bounds`); ``"free"`` is the bare network.
    resolve_collisions : bool
        Move garment vertices inside the body out, with their neighbours
        (:mod:`clothlayer.synthesis.collision`).

    Returns
    -------
    SynthesisResult
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValidationError("fps must be a positive number", field="fps", value=fps)
    shape = dict(shape or {})
    pose = np.asarray(pose, dtype=np.float64)
    translation = np.asarray(translation, dtype=np.float64)
    if pose.ndim != 3 or pose.shape[0] == 0:
        raise ValidationError("pose must have shape (frames, joints, 3)", field="pose",
                              value=tuple(pose.shape))
    if translation.shape != (pose.shape[0], 3):
        raise ValidationError(f"translation must have shape ({pose.shape[0]}, 3)",
                              field="translation", value=tuple(translation.shape))
    if not (np.isfinite(pose).all() and np.isfinite(translation).all()):
        raise ValidationError("pose and translation must be finite", field="pose")
    body = load_body_model(model.body_model)
    inputs = model_inputs(model, pose, translation, fps, dict(parameters or {}))
    outside = outside_range(inputs, model.input_columns, model.input_ranges, RANGE_TOLERANCE)
    warnings = range_warnings(model, inputs, outside)
    coefficients = predict_coefficients(model, inputs, extrapolation, RANGE_TOLERANCE)
    transforms = body.joint_transforms(shape, pose, translation, float32=True)
    rest = body.rest_vertices(shape)
    w_c = model.cloth_weights()
    # the PCA decode without its mean in float32 (the mean rides with the anchors): the garment
    # is LBS(anchors + mean + d_t), the mean garment LBS(anchors + mean) (module posing)
    displacement = (coefficients.astype(np.float32) @ _components32(model)).reshape(
        len(pose), 3, model.n_vertices)
    mean_rest = model.offset_layer().anchors(rest) + model.pca.mean_.reshape(model.n_vertices, 3)
    # the mean garment carried by the body: what the motion alone does to it
    clothing, mean_garment = posing.repose_coordinates(w_c, transforms, mean_rest,
                                                       displacement)
    del displacement
    # the body about its root joint in float32, queried as it is (no float64 copy unless asked)
    body_local, body_origin = posing.pose_rest_local(body.skinning_weights, transforms, rest)
    surface = BodySurface.from_local(body_local, body_origin, body.faces)
    edges, adjacency = _topology(model)
    query = surface.query(clothing, edges=edges)
    before = None
    if resolve_collisions:
        before = query.depth_mm
        clothing, query = push_out(clothing, model.faces, surface, query=query,
                                   adjacency=adjacency)
    envelope = model.training_envelope()
    reference = envelope.edge_lengths
    if reference is None:  # an older model: the mean garment's, over the synthesized poses
        reference = np.median(edge_lengths(mean_garment, edges), axis=0)
    per_column, frames_out = out_of_range(outside, model.input_columns)
    quality = quality_report(clothing, model.faces, query.depth_mm, fps, envelope, reference,
                             mean_garment, per_column, frames_out,
                             resolved_depth_mm=before, edges=edges)
    body_seq = None
    if include_body:
        body_vertices = body_local.astype(np.float64)
        body_vertices += body_origin[:, None, :]
        body_seq = MeshSequence(body_vertices, body.faces, fps=fps, source=body.name)
    return SynthesisResult(
        clothing=MeshSequence(clothing, model.faces, fps=fps, uvs=model.uvs,
                              face_uvs=model.face_uvs, source="synthesis"),
        body=body_seq, warnings=warnings, coefficients=coefficients, quality=quality,
    )
