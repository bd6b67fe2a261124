"""Fixtures the core's test modules share: computations several modules made alike."""

from __future__ import annotations

import pytest

from clothlayer.model import ClothingModel
from clothlayer.sequence import Dataset

from ..conftest import SMALL_TOPOLOGY


@pytest.fixture(scope="session")
def walk_dataset() -> Dataset:
    """Four walks of a skirt whose deformation depends on pose and speed (seed 1, 80 frames)."""
    from clothlayer.synthetic import generate_dataset

    return generate_dataset(n_sequences=4, n_frames=80, topology=SMALL_TOPOLOGY, seed=1)


@pytest.fixture(scope="session")
def walk_model(walk_dataset: Dataset) -> ClothingModel:
    """The skirt trained on ``walk_dataset`` with 20 components: test_pipeline's model and
    test_synthesis_collision's (the quality bench's), which each trained it alike before."""
    from clothlayer.training import TrainingConfig, train_model

    return train_model(walk_dataset, TrainingConfig(n_components=20))
