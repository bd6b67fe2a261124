"""The clothing sample of the estimation's clothing-to-body term (``objective.cloth_sample``)."""

from __future__ import annotations

import numpy as np

from clothlayer.estimation.objective import cloth_sample


def test_one_vertex_per_occupied_cell() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform(0.0, 0.3, size=(5000, 3))
    cell = 0.05
    idx = cloth_sample(points, cell)
    keys = np.floor(points / cell).astype(int)
    occupied = {tuple(k) for k in keys}
    chosen = [tuple(k) for k in keys[idx]]
    assert len(chosen) == len(set(chosen)) == len(occupied)  # every cell once
    assert np.all(np.diff(idx) > 0)  # sorted, no repeats


def test_dense_surface_is_thinned_to_the_cell() -> None:
    # a 1 m x 1 m plane sampled at 5 mm, thinned at 5 cm: one vertex per 5 cm square
    g = np.linspace(0.0, 0.999, 200)
    x, y = np.meshgrid(g, g)
    plane = np.stack([x.ravel(), y.ravel(), np.full(x.size, 0.5)], 1)
    idx = cloth_sample(plane, 0.05)
    assert len(idx) == 400
    # the sample covers the plane: every vertex within a cell's diagonal of a sampled one
    from scipy.spatial import cKDTree

    assert cKDTree(plane[idx]).query(plane)[0].max() < 0.05 * np.sqrt(2)
