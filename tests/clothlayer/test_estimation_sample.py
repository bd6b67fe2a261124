"""The clothing sample of the estimation's clothing-to-body term (``objective.cloth_sample``)."""

from __future__ import annotations

import numpy as np

from clothlayer.estimation.objective import cloth_sample


def test_sample_is_distinct_sorted_and_fixed() -> None:
    idx = cloth_sample(10_000, 2_458)
    assert len(idx) == 2_458 and len(np.unique(idx)) == 2_458
    assert np.all(np.diff(idx) > 0) and idx.min() >= 0 and idx.max() < 10_000
    assert np.array_equal(idx, cloth_sample(10_000, 2_458))  # one sample for every call


def test_small_clothing_is_taken_whole() -> None:
    assert np.array_equal(cloth_sample(500, 2_458), np.arange(500))


def test_sample_keeps_the_vertex_density() -> None:
    # uniform over the vertices: a densely meshed part (a hand) keeps its share of the mean
    dense = np.zeros(10_000, dtype=bool)
    dense[:2_000] = True  # a fifth of the vertices
    share = dense[cloth_sample(10_000, 2_458)].mean()
    assert abs(share - 0.2) < 0.03
