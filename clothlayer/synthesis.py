"""From a trained model to a new clothing sequence (paper §5).

New body shape, new motion and new semantic parameters -> γ per frame -> PCA coefficients
(regression) -> offsets -> added to the new body's associated rest vertices -> reposed with the
blended transforms of the new pose (Eq. 3–4 inverted). Every step is batched over frames.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clothlayer.body.anny_model import load_body_model
from clothlayer.body.skinning import skin
from clothlayer.errors import ValidationError
from clothlayer.model import ClothingModel
from clothlayer.sequence import MeshSequence
from clothlayer.training import model_inputs
from clothlayer.typed import FloatArray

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
        The predicted PCA coefficients.
    """

    clothing: MeshSequence
    body: MeshSequence | None
    warnings: list[str] = field(default_factory=list)
    coefficients: FloatArray | None = None


def range_warnings(model: ClothingModel, inputs: FloatArray) -> list[str]:
    """Name every input column whose values leave the training range.

    Parameters
    ----------
    inputs : (T, P) float
        γ per frame, in the model's column order.
    """
    out = []
    for col, name in enumerate(model.input_columns):
        lo, hi = model.input_ranges[name]
        slack = RANGE_TOLERANCE * max(hi - lo, 1e-9)
        values = inputs[:, col]
        below, above = values < lo - slack, values > hi + slack
        if below.any() or above.any():
            n = int((below | above).sum())
            out.append(
                f"{name} leaves the training range [{lo:.4g}, {hi:.4g}] on {n} of "
                f"{len(values)} frames (seen {values.min():.4g} to {values.max():.4g})"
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
    warnings = range_warnings(model, inputs)
    coefficients = model.regressor.predict(inputs)
    offsets = model.pca.inverse_transform(coefficients).reshape(len(pose), model.n_vertices, 3)
    transforms = body.joint_transforms(shape, pose, translation)
    rest = body.rest_vertices(shape)
    layer = model.offset_layer()
    clothing = layer.repose(offsets, transforms, rest, cloth_weights=model.cloth_weights())
    body_seq = None
    if include_body:
        body_seq = MeshSequence(skin(body.skinning_weights, transforms, rest), body.faces,
                                fps=fps, source=body.name)
    return SynthesisResult(
        clothing=MeshSequence(clothing, model.faces, fps=fps, uvs=model.uvs,
                              face_uvs=model.face_uvs, source="synthesis"),
        body=body_seq, warnings=warnings, coefficients=coefficients,
    )
