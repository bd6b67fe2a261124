"""From a dataset of sequences to a trained :class:`~clothlayer.model.ClothingModel`.

The steps follow the paper: associate the garment to the body (§3.1; the paper uses one
reference frame pair, here each vertex keeps the association of the frame, among several, whose
body region explains its motion best: :func:`associate_dataset`); turn every frame into an
offset vector (Eq. 3–4); reduce them by PCA (§3.2); regress the PCA coefficients from the
semantic parameters (§3.3). 20 % of the frames (``test_fraction``) are held out before anything
is fitted, so the model's manifest carries honest E_train / E_pred figures (Table 2); the PCA
error curve (Table 1) is measured on the training frames, in posed space, as the paper
measures it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from collections.abc import Sequence as Seq
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clothlayer.association import associate, most_consistent
from clothlayer.body.anny_model import AnnyBody, load_body_model
from clothlayer.body.skinning import skin
from clothlayer.constants import DEFAULT_N_FUZZY, HIDDEN_UNITS, VALIDATION_FRACTION
from clothlayer.envelope import measure_envelope
from clothlayer.errors import ClothlayerError, ValidationError
from clothlayer.features import (
    MotionFeatures,
    flatten_parameters,
    parameter_columns,
    select_moving_joints,
)
from clothlayer.model import ClothingModel
from clothlayer.offsets import OffsetLayer, offset_spread
from clothlayer.regression import ClothingRegressor
from clothlayer.sequence import Dataset, Sequence
from clothlayer.simulation import unique_edges
from clothlayer.subspace import OffsetPCA
from clothlayer.typed import BoolArray, FloatArray, IntArray

ProgressFn = Callable[[str, float], None]
StopFn = Callable[[], bool]

#: Component counts at which the posed-space error curve (Table 1) is reported.
TABLE1_COMPONENTS = (1, 5, 10, 20, 40, 100)
#: Training frames (over all sequences) on which the candidate associations are scored: enough
#: to cover a clip's range of poses, few enough that scoring costs a fraction of the fit.
ASSOCIATION_SCORE_FRAMES = 96
#: Neighbour-averaging steps on the spreads before each vertex chooses its frame's association
#: (:func:`clothlayer.association.most_consistent`): 2 rings keep neighbours on one frame's
#: rows. On test_pipeline's synthetic walks E_train 0.32 -> 0.10 mm against 0 steps (0.14 with
#: the single reference frame); on bench/generalization_report.py's real simulations the
#: quasi-static layer is 1-2 % worse than with 0 steps and the model within its run-to-run
#: spread (better on 6 of 15 held-out clips).
ASSOCIATION_SMOOTHING = 2
#: Frames decoded and reposed at a time when measuring the posed-space errors: a few MB of a
#: 10k-vertex garment, and a kernel call per chunk amortised over ~10^6 vertex-frames.
POSED_ERROR_FRAMES = 32


class TrainingCancelled(ClothlayerError):
    """Raised when ``should_stop`` asked training to stop."""


@dataclass
class TrainingConfig:
    """Hyper-parameters of a training run (stored in the model manifest).

    Attributes
    ----------
    n_components : int or None
        PCA components (paper: 40 for one subject in one garment, 100 for several);
        None keeps them all.
    target_error_mm : float or None
        Instead of ``n_components``: the fewest components whose training error is below this.
    n_fuzzy : int
        n_f, body vertices per clothing vertex.
    hidden_units : list of int
        Hidden layer sizes (paper: 60, 80).
    max_iterations : int
        L-BFGS iteration cap.
    validation_fraction : float
        Share of training frames each validation fold holds out for early stopping (paper:
        20 %): ``1 / validation_fraction`` networks, each stopped on its fold (whole
        sequences when there are several), averaged and shrunk toward the mean offsets
        (:mod:`clothlayer.regression`).
    test_fraction : float
        Share of each sequence's frames held out for E_pred (paper: 20 %).
    parameter_noise : float
        Std of Gaussian noise on per-sequence parameters, in units of their spread.
    noise_copies : int
        Noisy replicas of each training frame when per-sequence parameters exist.
    reduce_parameters : dict of str to int
        Per-sequence vector parameters to reduce by PCA first (e.g. ``{"material": 4}``).
    reference_sequence : str or None
        Sequence whose frame ``reference_frame`` is used for the association (default: first).
    reference_frame : int
    association_frames : int
        Frames the association is made on (the reference frame and others spread over the
        data); each clothing vertex keeps the one whose offsets vary least over the training
        frames (:func:`associate_dataset`). 1 is the paper's single reference frame.
    seed : int
    feature_smoothing : int
        Frames of the centred moving average over the motion features (1: off; see
        :class:`~clothlayer.features.MotionFeatures`): for bodies estimated from captures.
    """

    n_components: int | None = 40
    target_error_mm: float | None = None
    n_fuzzy: int = DEFAULT_N_FUZZY
    hidden_units: list[int] = field(default_factory=lambda: list(HIDDEN_UNITS))
    max_iterations: int = 1500
    validation_fraction: float = VALIDATION_FRACTION
    test_fraction: float = 0.2
    parameter_noise: float = 0.1
    noise_copies: int = 4
    reduce_parameters: dict[str, int] = field(default_factory=dict)
    reference_sequence: str | None = None
    reference_frame: int = 0
    association_frames: int = 8
    seed: int = 0
    feature_smoothing: int = 1

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> TrainingConfig:
        """Build a config, refusing unknown keys and out-of-range values by name."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValidationError(f"unknown training option; known: {sorted(known)}",
                                  field=f"config.{unknown[0]}", value=unknown[0])
        config = cls(**dict(values))
        config.validate()
        return config

    def to_dict(self) -> dict[str, Any]:
        """The config as JSON-ready data."""
        return dataclasses.asdict(self)

    def validate(self) -> None:
        """Raise :class:`ValidationError` naming the first bad option."""
        checks: list[tuple[str, bool]] = [
            ("n_components", self.n_components is None
             or (isinstance(self.n_components, int) and self.n_components >= 1)),
            ("target_error_mm", self.target_error_mm is None or self.target_error_mm > 0),
            ("n_fuzzy", isinstance(self.n_fuzzy, int) and 1 <= self.n_fuzzy <= 32),
            ("hidden_units", len(self.hidden_units) >= 1
             and all(isinstance(h, int) and h >= 1 for h in self.hidden_units)),
            ("max_iterations", isinstance(self.max_iterations, int) and self.max_iterations >= 1),
            ("validation_fraction", 0.0 <= self.validation_fraction < 1.0),
            ("test_fraction", 0.0 <= self.test_fraction < 1.0),
            ("parameter_noise", self.parameter_noise >= 0),
            ("noise_copies", isinstance(self.noise_copies, int) and self.noise_copies >= 0),
            ("reference_frame", isinstance(self.reference_frame, int)
             and self.reference_frame >= 0),
            ("association_frames", isinstance(self.association_frames, int)
             and 1 <= self.association_frames <= 64),
            ("feature_smoothing", isinstance(self.feature_smoothing, int)
             and 1 <= self.feature_smoothing <= 31),
        ]
        for name, ok in checks:
            if not ok:
                raise ValidationError("invalid training option", field=f"config.{name}",
                                      value=getattr(self, name))


@dataclass
class PreparedSequence:
    """A sequence turned into the arrays the fit needs; its offsets are rows of the matrix
    :func:`prepare_sequences` returns (``train_frames`` in one block, ``test_frames`` in
    another)."""

    sequence: Sequence
    transforms: FloatArray  # (T, J, 4, 4)
    body_rest: FloatArray  # (V, 3)
    train_frames: IntArray  # (t,) the frames fitted on, in order
    test_frames: IntArray  # (T - t,) the frames held out for E_pred, in order


def _body_for(dataset: Dataset) -> AnnyBody:
    names = {s.body.model for s in dataset.sequences}
    if len(names) != 1:
        raise ValidationError("all sequences of a dataset must use one body model",
                              field="body.model", value=sorted(names))
    body = load_body_model(names.pop())
    for seq in dataset.sequences:
        if seq.body.pose is None or seq.body.translation is None:
            raise ValidationError(
                "this body has meshes but no pose; supply shape and pose (body.npz) or run "
                "body estimation first", file=seq.body.source or seq.name, field="body.pose",
            )
        if seq.body.pose.shape[1] != body.n_joints:
            raise ValidationError(f"body pose must have {body.n_joints} joints for {body.name}",
                                  file=seq.body.source or seq.name, field="body.pose",
                                  value=int(seq.body.pose.shape[1]))
    return body


def association_frames(dataset: Dataset, reference: tuple[int, int], count: int
                       ) -> list[tuple[int, int]]:
    """The frames the candidate associations are made on: the reference frame first, then
    ``count - 1`` frames spread evenly over all frames of all sequences (duplicates dropped).

    Parameters
    ----------
    dataset : Dataset
    reference : (sequence index, frame)
    count : int
        At most this many frames (1: the reference frame alone, the paper's rule).

    Returns
    -------
    list of (sequence index, frame)
    """
    lengths = np.array([s.clothing.n_frames for s in dataset.sequences])
    starts = np.concatenate([[0], np.cumsum(lengths)])
    spots = ((np.arange(count - 1) + 0.5) * starts[-1] / max(count - 1, 1)).astype(np.int64)
    seq = np.searchsorted(starts, spots, side="right") - 1
    out = [reference]
    for i, k in zip(seq.tolist(), (spots - starts[seq]).tolist(), strict=True):
        if (i, k) not in out:
            out.append((i, k))
    return out


def score_frames(dataset: Dataset, total: int, usable: Seq[BoolArray] | None = None
                 ) -> list[IntArray]:
    """Frames of each sequence the candidate associations are scored on: at most ``total``
    over the dataset, evenly spaced within each sequence's usable frames and shared in
    proportion to their number.

    Parameters
    ----------
    dataset : Dataset
    total : int
    usable : sequence of (T_i,) bool, optional
        Frames that may be used (e.g. not the ones held out for E_pred); default all.

    Returns
    -------
    list of (n_i,) int
        One array of frame indices per sequence.
    """
    masks = ([np.ones(s.clothing.n_frames, dtype=bool) for s in dataset.sequences]
             if usable is None else [np.asarray(m, dtype=bool) for m in usable])
    frames = [np.flatnonzero(m) for m in masks]
    lengths = np.array([len(f) for f in frames])
    share = np.floor(lengths * min(1.0, total / max(int(lengths.sum()), 1))).astype(np.int64)
    share = np.minimum(np.maximum(share, 1), lengths)
    return [f[np.unique(np.linspace(0, len(f) - 1, int(m)).round().astype(np.int64))]
            if m else f for f, m in zip(frames, share, strict=True)]


def associate_dataset(dataset: Dataset, body: AnnyBody, config: TrainingConfig,
                      usable: Seq[BoolArray] | None = None, *,
                      transforms: Seq[FloatArray] | None = None) -> OffsetLayer:
    """The association of the garment to the body (paper §3.1), made consistent over frames.

    The paper associates on one reference frame pair. With ``config.association_frames > 1``
    the association is also made on other frames spread over the training data
    (:func:`association_frames`; the reference frame first), and each clothing vertex keeps the
    candidate whose offsets vary least over the training frames (:func:`score_frames`,
    :func:`clothlayer.offsets.offset_spread`, :func:`clothlayer.association.most_consistent`):
    the body region that explains its motion, not whichever part was nearest on one frame (a
    hand brushing a skirt).

    Parameters
    ----------
    dataset : Dataset
    body : AnnyBody
    config : TrainingConfig
        ``reference_sequence``, ``reference_frame``, ``association_frames`` and ``n_fuzzy``.
    usable : sequence of (T_i,) bool, optional
        Per sequence, the frames the candidates may be scored on (training passes the frames
        not held out for E_pred); default all. The candidates themselves are made on
        :func:`association_frames`, as the paper's reference frame may be any frame.
    transforms : sequence of (T_i, J, 4, 4) float, optional
        Every sequence's joint transforms, all frames, when the caller has them (training
        does); else those of the frames used are computed here.

    Returns
    -------
    OffsetLayer
    """
    ref_index = 0
    if config.reference_sequence is not None:
        match = [i for i, s in enumerate(dataset.sequences)
                 if s.name == config.reference_sequence]
        if not match:
            raise ValidationError("reference sequence not in the dataset",
                                  field="config.reference_sequence",
                                  value=config.reference_sequence)
        ref_index = match[0]
    ref = dataset.sequences[ref_index]
    k = config.reference_frame
    if k >= ref.clothing.n_frames:
        raise ValidationError("reference frame beyond the sequence", file=ref.name,
                              field="config.reference_frame", value=k)
    frames = association_frames(dataset, (ref_index, k), config.association_frames)

    def frame_transforms(i: int, idx: IntArray) -> FloatArray:
        if transforms is not None:
            return transforms[i][idx]
        seq = dataset.sequences[i]
        assert seq.body.pose is not None and seq.body.translation is not None
        return body.joint_transforms(seq.body.shape, seq.body.pose[idx],
                                     seq.body.translation[idx])

    candidates = []
    for i, f in frames:  # a handful of frames, each association vectorised
        seq = dataset.sequences[i]
        body_posed = skin(body.skinning_weights, frame_transforms(i, np.array([f])),
                          body.rest_vertices(seq.body.shape))[0]
        candidates.append(associate(seq.clothing.vertices[f], seq.clothing.faces, body_posed,
                                    body.faces, n_f=config.n_fuzzy))
    if len(candidates) == 1:
        return OffsetLayer(candidates[0].indices, candidates[0].weights, body.skinning_weights)
    picked = score_frames(dataset, ASSOCIATION_SCORE_FRAMES, usable)
    rests = [body.rest_vertices(seq.body.shape) for seq in dataset.sequences]
    # without the caller's transforms, only the scored frames' are computed (and their
    # clothing copied); with them, the clothing is read in place
    scored_transforms = (None if transforms is not None else
                         [frame_transforms(i, idx) for i, idx in enumerate(picked)])
    rows = np.cumsum([0] + [len(idx) for idx in picked])
    # one buffer for every candidate's offsets, its spread taken in place: nothing else the
    # size of the scored offsets is made
    buffer = np.empty((int(rows[-1]), dataset.sequences[0].clothing.n_vertices, 3))
    spreads = []
    for c in candidates:
        layer = OffsetLayer(c.indices, c.weights, body.skinning_weights)
        w_c = layer.cloth_weights
        for i, (seq, idx) in enumerate(zip(dataset.sequences, picked, strict=True)):
            out = buffer[rows[i]:rows[i + 1]]
            if scored_transforms is None:
                assert transforms is not None
                layer.extract(seq.clothing.vertices, transforms[i], rests[i], w_c, frames=idx,
                              out=out)
            else:
                layer.extract(seq.clothing.vertices[idx], scored_transforms[i], rests[i], w_c,
                              out=out)
        spreads.append(offset_spread(buffer, overwrite=True))
    spread = np.stack(spreads)
    chosen = most_consistent(candidates, spread, cloth_faces=dataset.sequences[0].clothing.faces,
                             smoothing=ASSOCIATION_SMOOTHING)
    return OffsetLayer(chosen.indices, chosen.weights, body.skinning_weights)


def sequence_transforms(dataset: Dataset, body: AnnyBody) -> list[FloatArray]:
    """Every sequence's joint transforms, all frames: ``(T_i, J, 4, 4)`` each."""
    out = []
    for seq in dataset.sequences:
        assert seq.body.pose is not None and seq.body.translation is not None
        out.append(body.joint_transforms(seq.body.shape, seq.body.pose, seq.body.translation))
    return out


def prepare_sequences(
    dataset: Dataset, body: AnnyBody, layer: OffsetLayer,
    held_out: Seq[BoolArray] | None = None, transforms: Seq[FloatArray] | None = None,
) -> tuple[list[PreparedSequence], FloatArray]:
    """Offsets (Eq. 3–4) of every frame of every sequence, in one matrix.

    The rows are every sequence's training frames (those not ``held_out``), sequence after
    sequence, then every sequence's held-out frames likewise: the training rows are one block,
    the PCA's input as a view, and each frame's offsets are written in place (the matrix is
    the only array its size; issue 21 measured a copy of the training rows and the unposing's
    temporaries at 4.4x the matrix).

    Parameters
    ----------
    dataset : Dataset
    body : AnnyBody
    layer : OffsetLayer
    held_out : sequence of (T_i,) bool, optional
        The frames held out for E_pred; default none.
    transforms : sequence of (T_i, J, 4, 4) float, optional
        :func:`sequence_transforms`, when the caller has them.

    Returns
    -------
    prepared : list of PreparedSequence
    offsets : (Σ T_i, n_C, 3) float64
    """
    w_c = layer.cloth_weights
    if transforms is None:
        transforms = sequence_transforms(dataset, body)
    masks = ([np.zeros(s.clothing.n_frames, dtype=bool) for s in dataset.sequences]
             if held_out is None else [np.asarray(m, dtype=bool) for m in held_out])
    out = [PreparedSequence(seq, tr, body.rest_vertices(seq.body.shape), np.flatnonzero(~m),
                            np.flatnonzero(m))
           for seq, tr, m in zip(dataset.sequences, transforms, masks, strict=True)]
    n_train = sum(len(p.train_frames) for p in out)
    offsets = np.empty((n_train + sum(len(p.test_frames) for p in out),
                        dataset.sequences[0].clothing.n_vertices, 3))
    starts = {"train": 0, "test": n_train}
    for split in ("train", "test"):
        for p in out:
            frames = p.train_frames if split == "train" else p.test_frames
            start = starts[split]
            layer.extract(p.sequence.clothing.vertices, p.transforms, p.body_rest, w_c,
                          frames=frames, out=offsets[start:start + len(frames)])
            starts[split] = start + len(frames)
    return out, offsets


def split_frames(n_frames: int, fraction: float, rng: np.random.Generator) -> BoolArray:
    """Boolean mask of the held-out frames of one sequence (random, at least one kept)."""
    n_test = int(round(fraction * n_frames))
    n_test = min(n_test, n_frames - 1)
    mask = np.zeros(n_frames, dtype=bool)
    if n_test > 0:
        mask[rng.choice(n_frames, size=n_test, replace=False)] = True
    return mask


def _parameter_matrix(
    dataset: Dataset, names: list[str], config: TrainingConfig
) -> tuple[list[FloatArray], list[str], dict[str, tuple[FloatArray, FloatArray]]]:
    """Per-sequence parameter vectors, with the requested PCA reductions (§5.2)."""
    unknown = sorted(set(config.reduce_parameters) - set(names))
    if unknown:
        raise ValidationError("cannot reduce an unknown parameter",
                              field=f"config.reduce_parameters.{unknown[0]}", value=unknown[0])
    reduction: dict[str, tuple[FloatArray, FloatArray]] = {}
    for name, rank in config.reduce_parameters.items():
        mat = np.stack([np.atleast_1d(np.asarray(s.parameters[name], dtype=np.float64))
                        for s in dataset.sequences])
        mean = mat.mean(axis=0)
        _, _, vt = np.linalg.svd(mat - mean, full_matrices=False)
        reduction[name] = (mean, vt[: min(rank, len(vt))])
    rows: list[FloatArray] = []
    columns: list[str] = []
    for seq in dataset.sequences:
        parts: list[FloatArray] = []
        cols: list[str] = []
        for name in names:
            value = np.atleast_1d(np.asarray(seq.parameters[name], dtype=np.float64))
            if name in reduction:
                mean, comps = reduction[name]
                parts.append(comps @ (value - mean))
                cols.extend(f"{name}.pc{i}" for i in range(len(comps)))
            else:
                parts.append(value)
                cols.extend(parameter_columns({name: seq.parameters[name]}, [name]))
        rows.append(np.concatenate(parts) if parts else np.zeros(0))
        columns = cols
    return rows, columns, reduction


def model_inputs(model: ClothingModel, pose: FloatArray, translation: FloatArray, fps: float,
                 parameters: Mapping[str, Any]) -> FloatArray:
    """γ of every frame for a trained model: motion features plus its per-sequence parameters.

    Returns
    -------
    (T, P) float64
    """
    motion = model.features.compute(pose, translation, fps)
    # one check for missing and unknown names, in the model's order
    flatten_parameters(parameters, model.parameter_names)
    if not model.parameter_names:
        return motion
    values = []
    for name in model.parameter_names:
        flat = flatten_parameters({name: parameters[name]}, [name])
        if name in model.parameter_reduction:
            mean, comps = model.parameter_reduction[name]
            if flat.shape != mean.shape:
                raise ValidationError(f"parameter must have {mean.size} values",
                                      field=f"parameters.{name}", value=flat.size)
            flat = comps @ (flat - mean)
        values.append(flat)
    per_seq = np.concatenate(values)
    return np.concatenate([motion, np.broadcast_to(per_seq, (len(motion), per_seq.size))], axis=1)


def train_model(
    dataset: Dataset,
    config: TrainingConfig | None = None,
    *,
    progress: ProgressFn | None = None,
    should_stop: StopFn | None = None,
) -> ClothingModel:
    """Train a clothing model on a dataset.

    Parameters
    ----------
    dataset : Dataset
        Sequences of one garment on one body model, with shape and pose.
    config : TrainingConfig, optional
    progress : callable(stage, fraction), optional
        Called as the stages ``association``, ``offsets``, ``subspace``, ``regression``,
        ``evaluation`` advance.
    should_stop : callable, optional
        Polled between steps; True raises :class:`TrainingCancelled`.

    Returns
    -------
    ClothingModel
    """
    config = config or TrainingConfig()
    config.validate()
    started = time.perf_counter()

    def report(stage: str, fraction: float) -> None:
        if progress is not None:
            progress(stage, fraction)
        if should_stop is not None and should_stop():
            raise TrainingCancelled("training was cancelled", field="stage", value=stage)

    report("association", 0.0)
    body = _body_for(dataset)
    rng = np.random.default_rng(config.seed)
    test_masks = [split_frames(s.clothing.n_frames, config.test_fraction, rng)
                  for s in dataset.sequences]
    transforms = sequence_transforms(dataset, body)
    # the association is scored on training frames only: E_pred stays a held-out figure
    layer = associate_dataset(dataset, body, config, usable=[~m for m in test_masks],
                              transforms=transforms)
    w_c = layer.cloth_weights
    report("offsets", 0.15)
    prepared, offsets = prepare_sequences(dataset, body, layer, test_masks, transforms)
    n_c = dataset.sequences[0].clothing.n_vertices
    n_train = sum(len(p.train_frames) for p in prepared)
    x_train_off = offsets[:n_train].reshape(n_train, 3 * n_c)  # views: no copy of the offsets
    x_test_off = offsets[n_train:].reshape(len(offsets) - n_train, 3 * n_c)

    report("subspace", 0.3)
    full = OffsetPCA(n_components=None).fit(x_train_off)
    if config.target_error_mm is not None:
        pca = OffsetPCA(target_error_mm=config.target_error_mm).fit(x_train_off)
    else:
        k = min(config.n_components or full.n_components_, full.n_components_)
        pca = OffsetPCA.from_arrays(_truncate(full, k))  # nested subspaces: no second fit
    curve = full.error_curve(x_train_off)

    # imported here: clothlayer.synthesis imports this module
    from clothlayer.synthesis.kernels import posed_error_sum

    anchors = [layer.anchors(p.body_rest) for p in prepared]

    def posed_error_mm(coef: FloatArray, decode: Callable[[FloatArray], FloatArray],
                       split: str) -> float:
        """Mean vertex error of the garment reposed from the offsets ``decode(coef)`` (one
        row of coefficients per frame of ``split``, "train" or "test", sequence after
        sequence) against the captured garment. Decoded and measured
        :data:`POSED_ERROR_FRAMES` frames at a time, one kernel each, summed: neither the
        reconstructed offsets nor the reposed garment is ever formed whole (each would be a
        matrix the size of the offsets)."""
        total, count, start = 0.0, 0, 0
        for p, rest in zip(prepared, anchors, strict=True):
            frames = p.train_frames if split == "train" else p.test_frames
            for c0 in range(0, len(frames), POSED_ERROR_FRAMES):
                f = frames[c0:c0 + POSED_ERROR_FRAMES]
                d = decode(coef[start + c0:start + c0 + len(f)]).reshape(len(f), n_c, 3)
                total += posed_error_sum(w_c, p.transforms, rest, d,
                                         p.sequence.clothing.vertices, f)
            count += len(frames) * n_c
            start += len(frames)
        return total / max(count, 1) * 1000.0

    train_masks = [~m for m in test_masks]

    table1_ks = sorted({k for k in TABLE1_COMPONENTS if k < full.n_components_}
                       | {full.n_components_, pca.n_components_})
    table1 = {}
    for k in table1_ks:
        sub = OffsetPCA.from_arrays(_truncate(full, k))
        table1[str(k)] = posed_error_mm(sub.transform(x_train_off), sub.inverse_transform,
                                        "train")
    a_train = pca.transform(x_train_off)
    # the subspace bound on the held-out frames: what a perfect regressor would reach
    e_pca_test = (posed_error_mm(pca.transform(x_test_off), pca.inverse_transform, "test")
                  if len(x_test_off) else None)
    del offsets, x_train_off, x_test_off, full  # the regression needs coefficients only

    report("regression", 0.45)
    names = sorted(dataset.sequences[0].parameters)
    param_rows, param_cols, reduction = _parameter_matrix(dataset, names, config)
    features = MotionFeatures(
        tuple(select_moving_joints([p.sequence.body.pose for p in prepared  # type: ignore[misc]
                                    ], body.joint_names)),
        tuple(body.joint_names),
        config.feature_smoothing,
    )
    inputs = []
    for p, row in zip(prepared, param_rows, strict=True):
        pose, trans = p.sequence.body.pose, p.sequence.body.translation
        assert pose is not None and trans is not None
        motion = features.compute(pose, trans, p.sequence.clothing.fps)
        inputs.append(np.concatenate([motion, np.broadcast_to(row, (len(motion), row.size))],
                                     axis=1))
    columns = features.names + param_cols
    x_train = np.concatenate([x[m] for x, m in zip(inputs, train_masks, strict=True)])
    n_motion = len(features.names)
    regressor = ClothingRegressor(
        tuple(config.hidden_units), validation_fraction=config.validation_fraction,
        max_iterations=config.max_iterations,
        noise_columns=list(range(n_motion, len(columns))) if len(names) else [],
        noise_std=config.parameter_noise, noise_copies=config.noise_copies,
        random_state=config.seed,
    )

    def reg_progress(fraction: float) -> None:
        report("regression", 0.45 + 0.45 * fraction)

    # validation holds out whole sequences (or blocks of one): see clothlayer.regression
    groups = np.concatenate([np.full(int(m.sum()), i) for i, m in enumerate(train_masks)])
    regressor.fit(x_train, a_train, groups=groups, progress=reg_progress)

    report("evaluation", 0.92)
    e_train = posed_error_mm(regressor.predict(x_train), pca.inverse_transform, "train")
    metrics: dict[str, Any] = {
        "E_train_mm": e_train,
        "pca_error_mm": table1,
        "pca_offset_error_curve": {"k": curve["k"].tolist(),
                                   "mean_error_mm": curve["mean_error_mm"].tolist()},
        "n_train_frames": int(len(x_train)),
        "n_test_frames": int(sum(m.sum() for m in test_masks)),
        "regression_iterations": int(regressor.n_iterations_),
    }
    if any(m.any() for m in test_masks):
        x_test = np.concatenate([x[m] for x, m in zip(inputs, test_masks, strict=True)])
        metrics["E_pred_mm"] = posed_error_mm(regressor.predict(x_test), pca.inverse_transform,
                                              "test")
        metrics["E_pca_test_mm"] = e_pca_test
    x_all = np.concatenate(inputs)
    ranges = {c: [float(lo), float(hi)] for c, lo, hi in
              zip(columns, x_all.min(axis=0), x_all.max(axis=0), strict=True)}
    metrics["train_seconds"] = time.perf_counter() - started
    first = dataset.sequences[0].clothing
    # what bounded synthesis and its quality report compare against (clothlayer.envelope)
    envelope = measure_envelope(a_train, [s.clothing.vertices for s in dataset.sequences],
                                [s.clothing.fps for s in dataset.sequences],
                                unique_edges(first.faces), first.fps)
    model = ClothingModel(
        body_model=body.name, indices=layer.indices, weights=layer.weights, faces=first.faces,
        pca=pca, regressor=regressor, features=features, parameter_names=names,
        input_columns=columns, input_ranges=ranges, parameter_reduction=reduction,
        uvs=first.uvs, face_uvs=first.face_uvs, fps=first.fps, envelope=envelope,
        manifest={
            "config": config.to_dict(),
            "metrics": metrics,
            "dataset": {"name": dataset.name,
                        "sequences": [{"name": s.name, "frames": s.clothing.n_frames}
                                      for s in dataset.sequences]},
            "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        },
    )
    report("done", 1.0)
    return model


def _truncate(pca: OffsetPCA, k: int) -> dict[str, np.ndarray]:
    """Arrays of the first ``k`` components of a fitted PCA (exact: nested subspaces)."""
    arrays = dict(pca.to_arrays())
    for key, value in arrays.items():
        if key in ("components", "singular_values", "explained_variance"):
            arrays[key] = value[:k]
    if "n_components" in arrays:
        arrays["n_components"] = np.asarray(k)
    return arrays
