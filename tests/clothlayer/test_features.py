"""Motion features: the smoothing filter runs identically at training and at synthesis."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from clothlayer.errors import ValidationError
from clothlayer.features import MotionFeatures, moving_average
from clothlayer.model import ClothingModel
from clothlayer.synthetic import generate_dataset
from clothlayer.training import TrainingConfig, model_inputs, train_model
from tests.conftest import SMALL_TOPOLOGY


def test_moving_average_is_centred_and_keeps_the_ends() -> None:
    x = np.arange(10.0)[:, None] ** 2
    out = moving_average(x, 3)
    assert_allclose(out[1:-1, 0], (x[:-2, 0] + x[1:-1, 0] + x[2:, 0]) / 3)
    # the ends are not averaged with one side only: that would lag the motion
    assert out[0, 0] == x[0, 0] and out[-1, 0] == x[-1, 0]
    five = moving_average(x, 5)
    assert five[1, 0] == pytest.approx(x[:3, 0].mean()) and five[-2, 0] == pytest.approx(
        x[-3:, 0].mean())
    assert five[4, 0] == pytest.approx(x[2:7, 0].mean())
    # linear motion passes through an odd window unchanged, ends included (no lag)
    line = np.linspace(0.0, 2.0, 9)[:, None] * np.array([[1.0, -3.0]])
    assert_allclose(moving_average(line, 5), line, atol=1e-12)
    assert_allclose(moving_average(x, 1), x)
    # an even window is centred one frame late inside, odd and centred at the ends
    four = moving_average(x, 4)
    assert four[5, 0] == pytest.approx(x[3:7, 0].mean()) and four[0, 0] == x[0, 0]


def test_smoothing_reduces_jitter_and_round_trips_through_the_model(tmp_path: Path) -> None:
    ds = generate_dataset(n_sequences=2, n_frames=40, topology=SMALL_TOPOLOGY, seed=3)
    seq = ds.sequences[0]
    pose, trans = seq.body.pose, seq.body.translation
    assert pose is not None and trans is not None
    rng = np.random.default_rng(0)
    noisy = pose + rng.normal(0.0, 0.01, pose.shape)  # an estimated body's frame-to-frame jitter
    model = train_model(ds, TrainingConfig(n_components=10, feature_smoothing=5,
                                           max_iterations=50))
    assert model.features.smoothing == 5
    raw = MotionFeatures(model.features.joint_names, model.features.all_joint_names)
    rough = np.abs(np.diff(raw.compute(noisy, trans, 30.0), 2, axis=0)).mean()
    smooth = np.abs(np.diff(model.features.compute(noisy, trans, 30.0), 2, axis=0)).mean()
    assert smooth < 0.5 * rough, (smooth, rough)
    # the saved model applies the same filter at synthesis
    model.save(tmp_path / "m")
    loaded = ClothingModel.load(tmp_path / "m")
    assert loaded.features.smoothing == 5
    assert_allclose(model_inputs(loaded, noisy, trans, 30.0, {}),
                    model_inputs(model, noisy, trans, 30.0, {}))
    with pytest.raises(ValidationError, match="feature_smoothing"):
        TrainingConfig.from_dict({"feature_smoothing": 0})
