"""A trained clothing model: arrays in ``arrays.npz`` plus a JSON ``manifest.json``.

Never a pickle. The manifest records the configuration, the parameter names and the ranges
seen in training, the body model and the garment topology, the metrics, and the sha256 of every
file; :meth:`ClothingModel.load` refuses a folder whose files do not match it.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import sparse

from clothlayer import __version__
from clothlayer.body.anny_model import load_body_model
from clothlayer.envelope import TrainingEnvelope, derived_envelope
from clothlayer.errors import ModelIntegrityError
from clothlayer.features import MotionFeatures
from clothlayer.formats.archive import atomic_output
from clothlayer.offsets import OffsetLayer
from clothlayer.regression import ClothingRegressor
from clothlayer.subspace import OffsetPCA
from clothlayer.typed import FloatArray, IntArray

MODEL_FORMAT = "clothlayer-model"
MODEL_FORMAT_VERSION = 1
ARRAYS_FILE = "arrays.npz"
MANIFEST_FILE = "manifest.json"


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@dataclass
class ClothingModel:
    """Everything synthesis needs, and the record of how it was made.

    Attributes
    ----------
    body_model : str
        Body-model identifier (``"anny:<topology>"``).
    indices, weights : (n_C, n_f)
        Fuzzy association of the garment to the body.
    faces : (F, 3) int
        Garment triangles.
    pca : OffsetPCA
        Offset subspace.
    regressor : ClothingRegressor
        γ -> PCA coefficients.
    features : MotionFeatures
        Which motion features make up γ.
    parameter_names : list of str
        Per-sequence semantic parameters, in input order (after the motion features).
    parameter_reduction : dict
        Per parameter name, ``(mean (P,), components (r, P))`` when it was reduced by PCA.
    input_ranges : dict
        ``column -> [min, max]`` over the training frames, for out-of-range warnings and the
        input saturation of bounded synthesis.
    envelope : TrainingEnvelope or None
        The training data's coefficient ranges, fastest vertex, jitter and edge lengths
        (:mod:`clothlayer.envelope`); None for a model saved before they were recorded (see
        :meth:`training_envelope`).
    manifest : dict
        Configuration, metrics and provenance (see module docstring).
    """

    body_model: str
    indices: IntArray
    weights: FloatArray
    faces: IntArray
    pca: OffsetPCA
    regressor: ClothingRegressor
    features: MotionFeatures
    parameter_names: list[str]
    input_columns: list[str]
    input_ranges: dict[str, list[float]]
    parameter_reduction: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    uvs: FloatArray | None = None
    face_uvs: IntArray | None = None
    fps: float = 30.0
    envelope: TrainingEnvelope | None = None
    manifest: dict[str, Any] = field(default_factory=dict)

    @property
    def n_vertices(self) -> int:
        """Garment vertex count n_C."""
        return int(self.indices.shape[0])

    @property
    def parameter_ranges(self) -> dict[str, list[float]]:
        """Training range of every input column, ``column -> [min, max]``."""
        return self.input_ranges

    def training_envelope(self) -> TrainingEnvelope:
        """The stored envelope, or for an older model what its PCA gives (no speed, jitter or
        edge figures)."""
        if self.envelope is not None:
            return self.envelope
        return derived_envelope(self.pca, self.fps)

    def offset_layer(self) -> OffsetLayer:
        """The association bound to the body model's skinning weights."""
        body = load_body_model(self.body_model)
        return OffsetLayer(self.indices, self.weights, body.skinning_weights)

    def cloth_weights(self) -> sparse.csr_matrix:
        """Transferred skinning weights W_C (n_C, J), cached on first use."""
        cached = getattr(self, "_cloth_weights", None)
        if cached is None:
            cached = self.offset_layer().cloth_weights
            self._cloth_weights = cached
        return cached

    # ---------------------------------------------------------------- persistence

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays: dict[str, np.ndarray] = {
            "assoc_indices": self.indices, "assoc_weights": self.weights, "faces": self.faces,
        }
        if self.uvs is not None and self.face_uvs is not None:
            arrays["uvs"] = self.uvs
            arrays["face_uvs"] = self.face_uvs
        arrays.update({f"pca_{k}": v for k, v in self.pca.to_arrays().items()})
        arrays.update(self.regressor.to_arrays())
        for name, (mean, comps) in self.parameter_reduction.items():
            arrays[f"paramred_mean__{name}"] = mean
            arrays[f"paramred_comp__{name}"] = comps
        if self.envelope is not None:
            arrays.update(self.envelope.to_arrays())
        return arrays

    def save(self, directory: str | os.PathLike[str]) -> dict[str, Any]:
        """Write the model into a new (or empty) folder and return the manifest.

        The arrays are written to a temporary file in the folder and renamed into place, and the
        manifest, which names their checksum, goes last: a folder without a manifest is never a
        model.
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        if any(out.iterdir()):
            raise FileExistsError(f"{out} is not empty; a model version is never overwritten")
        with atomic_output(out / ARRAYS_FILE) as fh:
            np.savez(fh, allow_pickle=False, **self._arrays())
        manifest = dict(self.manifest)
        manifest.update({
            "format": MODEL_FORMAT,
            "format_version": MODEL_FORMAT_VERSION,
            "code_version": __version__,
            "body_model": self.body_model,
            "clothing": {"n_vertices": self.n_vertices, "n_faces": int(len(self.faces)),
                         "has_uvs": self.uvs is not None},
            "fps": self.fps,
            "features": {"joints": list(self.features.joint_names),
                         "all_joints": list(self.features.all_joint_names),
                         "smoothing": self.features.smoothing},
            "parameter_names": self.parameter_names,
            "input_columns": self.input_columns,
            "input_ranges": self.input_ranges,
            "n_components": int(self.pca.n_components_),
            **({"envelope": self.envelope.to_manifest()} if self.envelope is not None else {}),
            "files": {ARRAYS_FILE: sha256_file(out / ARRAYS_FILE)},
        })
        tmp_manifest = out / (MANIFEST_FILE + ".tmp")
        tmp_manifest.write_text(json.dumps(manifest, indent=2, sort_keys=True))
        os.replace(tmp_manifest, out / MANIFEST_FILE)
        self.manifest = manifest
        return manifest

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> ClothingModel:
        """Load a model folder, verifying every checksum first.

        Raises
        ------
        ModelIntegrityError
            If the manifest is missing or malformed, or a file's sha256 differs.
        """
        root = Path(directory)
        try:
            manifest = json.loads((root / MANIFEST_FILE).read_text())
        except FileNotFoundError as exc:
            raise ModelIntegrityError("model folder has no manifest", file=str(root)) from exc
        except json.JSONDecodeError as exc:
            raise ModelIntegrityError(f"manifest is not JSON: {exc}", file=MANIFEST_FILE) from exc
        if manifest.get("format") != MODEL_FORMAT:
            raise ModelIntegrityError("not a clothlayer model", file=MANIFEST_FILE,
                                      field="format", value=manifest.get("format"))
        files = manifest.get("files", {})
        if ARRAYS_FILE not in files:
            raise ModelIntegrityError("manifest lists no arrays file", file=MANIFEST_FILE,
                                      field="files")
        for name, expected in files.items():
            path = root / name
            if not path.is_file():
                raise ModelIntegrityError("model file is missing", file=name)
            actual = sha256_file(path)
            if actual != expected:
                raise ModelIntegrityError("model file does not match its checksum", file=name,
                                          field="sha256", value=actual)
        with np.load(root / ARRAYS_FILE, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        pca = OffsetPCA.from_arrays({k[4:]: v for k, v in arrays.items() if k.startswith("pca_")})
        regressor = ClothingRegressor.from_arrays(arrays)
        reduction = {
            k.split("__", 1)[1]: (arrays[k], arrays["paramred_comp__" + k.split("__", 1)[1]])
            for k in arrays if k.startswith("paramred_mean__")
        }
        features = MotionFeatures(tuple(manifest["features"]["joints"]),
                                  tuple(manifest["features"]["all_joints"]),
                                  int(manifest["features"].get("smoothing", 1)))
        return cls(
            body_model=manifest["body_model"],
            indices=arrays["assoc_indices"], weights=arrays["assoc_weights"],
            faces=arrays["faces"], pca=pca, regressor=regressor, features=features,
            parameter_names=list(manifest["parameter_names"]),
            input_columns=list(manifest["input_columns"]),
            input_ranges={k: list(v) for k, v in manifest["input_ranges"].items()},
            parameter_reduction=reduction,
            uvs=arrays.get("uvs"), face_uvs=arrays.get("face_uvs"),
            fps=float(manifest.get("fps", 30.0)),
            envelope=TrainingEnvelope.from_saved(arrays, manifest), manifest=manifest,
        )
