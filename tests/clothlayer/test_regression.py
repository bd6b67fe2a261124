"""The regression's validation folds, shrinkage toward the mean and input support."""

from __future__ import annotations

import numpy as np

from clothlayer.regression import ClothingRegressor, validation_folds


def test_folds_hold_out_whole_sequences_each_once() -> None:
    groups = np.repeat(np.arange(8), [90, 90, 90, 60, 90, 90, 90, 90])
    folds = validation_folds(groups, 0.2, np.random.default_rng(0))
    assert len(folds) == 5
    # every row held out exactly once, and no sequence split between folds
    np.testing.assert_array_equal(np.sum(folds, axis=0), 1)
    for mask in folds:
        for g in np.unique(groups[mask]):
            assert mask[groups == g].all()


def test_a_single_capture_is_validated_on_random_frames() -> None:
    groups = np.zeros(200, dtype=np.int64)
    folds = validation_folds(groups, 0.2, np.random.default_rng(0))
    assert len(folds) == 5 and all(m.sum() == 40 for m in folds)
    # frames, not blocks: the held-out frames of a fold are spread over the capture
    assert np.diff(np.flatnonzero(folds[0])).min() < np.diff(np.flatnonzero(folds[0])).max()
    assert validation_folds(groups, 0.0, np.random.default_rng(0))[0].sum() == 0


def _sequences(rng: np.random.Generator, n_seq: int, frames: int, noise_only: bool
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inputs drawn per sequence; outputs a function of them, or per-sequence noise only."""
    xs, ys, gs = [], [], []
    for i in range(n_seq):
        x = rng.normal(size=(frames, 6)) + rng.normal(size=6)
        y = (rng.normal(size=(1, 3)).repeat(frames, axis=0) if noise_only
             else np.stack([np.sin(x[:, 0]), x[:, 1] * x[:, 2], x[:, 3]], axis=1))
        xs.append(x), ys.append(y), gs.append(np.full(frames, i))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)


def test_what_does_not_generalise_across_sequences_is_shrunk_to_the_mean() -> None:
    rng = np.random.default_rng(1)
    x, y, g = _sequences(rng, 16, 30, noise_only=True)
    reg = ClothingRegressor((16,), max_iterations=200).fit(x, y, groups=g)
    assert len(reg.networks_) == 5
    # each sequence's outputs are a constant its inputs (offset per sequence) identify: the
    # networks memorise them, the out-of-fold predictions show it, and the shrinkage returns
    # (most of the way to) the mean
    assert reg.shrinkage_.mean() < 0.3, reg.shrinkage_
    x2, y2, g2 = _sequences(rng, 16, 30, noise_only=False)
    reg2 = ClothingRegressor((16,), max_iterations=200).fit(x2, y2, groups=g2)
    assert (reg2.shrinkage_ > 0.7).all(), reg2.shrinkage_


def test_support_falls_off_the_training_inputs_and_survives_saving() -> None:
    rng = np.random.default_rng(2)
    x, y, g = _sequences(rng, 6, 40, noise_only=False)
    reg = ClothingRegressor((16,), max_iterations=100).fit(x, y, groups=g)
    assert np.median(reg.support(x)) == 1.0
    far = x[:10] + 50.0
    assert (reg.support(far) < 0.1).all()
    back = ClothingRegressor.from_arrays(reg.to_arrays())
    np.testing.assert_allclose(back.predict(x), reg.predict(x))
    np.testing.assert_allclose(back.support(far), reg.support(far))
    # a model saved before the ensemble, the shrinkage and the distance: one network, support 1
    old = {k: v for k, v in reg.to_arrays().items()
           if not k.startswith("reg_net") and k not in (
               "reg_shrinkage", "reg_inverse_covariance", "reg_distance_reference",
               "reg_n_networks")}
    legacy = ClothingRegressor.from_arrays(old)
    assert len(legacy.networks_) == 1 and (legacy.support(far) == 1.0).all()
