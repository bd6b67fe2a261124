"""Tests of the offset PCA subspace (paper §3.2, §4.2)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from clothlayer.errors import NotFittedError, ValidationError
from clothlayer.subspace import OffsetPCA


def offsets(
    n_frames: int = 60,
    n_vertices: int = 400,
    rank: int = 8,
    noise_m: float = 1e-4,
    seed: int = 0,
    decay: float = 0.6,
) -> np.ndarray:
    """Cloth-like offsets in metres: a mean layer plus ``rank`` smooth modes, plus noise.

    Returns
    -------
    (n_frames, 3 * n_vertices) float64
    """
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n_vertices)
    freqs = np.arange(1, rank + 1)
    # Smooth modes along the vertex index, one per coordinate.
    phase = rng.uniform(0, 6, (rank, 1, 3))
    modes = np.sin(np.pi * freqs[:, None, None] * t[None, :, None] + phase)
    modes = modes.reshape(rank, -1)
    weights = 0.03 * decay ** np.arange(rank)
    coef = rng.standard_normal((n_frames, rank)) * weights
    mean = 0.02 + 0.01 * np.sin(3 * t)[:, None].repeat(3, axis=1).reshape(-1)
    return mean + coef @ modes + noise_m * rng.standard_normal((n_frames, 3 * n_vertices))


SOLVERS = ["gram", "randomized"]


@pytest.fixture(scope="module")
def X() -> np.ndarray:
    return offsets()


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("block_size", [90, 8192])
def test_fit_transform_equals_fit_then_transform(
    X: np.ndarray, solver: str, block_size: int
) -> None:
    a = OffsetPCA(6, solver=solver, block_size=block_size).fit(X).transform(X)  # type: ignore[arg-type]
    b = OffsetPCA(6, solver=solver, block_size=block_size).fit_transform(X)  # type: ignore[arg-type]
    assert a.shape == (X.shape[0], 6)
    assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("shape", [(60, 1200), (40, 30), (2, 9)])
def test_all_components_reconstruct_exactly(shape: tuple[int, int]) -> None:
    X = offsets(shape[0], shape[1] // 3, rank=min(8, shape[1] // 3), noise_m=1e-3, seed=1)
    model = OffsetPCA(block_size=96).fit(X)
    assert model.n_components_ == min(shape[0] - 1, shape[1])
    assert_allclose(model.inverse_transform(model.transform(X)), X, rtol=0, atol=1e-9)


@pytest.mark.parametrize("solver", SOLVERS)
def test_components_orthonormal(X: np.ndarray, solver: str) -> None:
    model = OffsetPCA(10, solver=solver).fit(X)  # type: ignore[arg-type]
    V = model.components_
    assert_allclose(V @ V.T, np.eye(10), rtol=0, atol=1e-12)
    assert np.all(np.diff(model.singular_values_) <= 0)


def test_gram_orthonormal_on_wide_spectrum() -> None:
    # Singular values spread over 5 decades: the Gram route must re-orthonormalise.
    X = offsets(50, 300, rank=12, noise_m=1e-7, decay=0.3, seed=2)
    model = OffsetPCA(solver="gram").fit(X)
    s = model.singular_values_
    assert s[0] / s[-1] > 1e4 and model.n_components_ == 49
    V = model.components_
    assert_allclose(V @ V.T, np.eye(V.shape[0]), rtol=0, atol=1e-12)
    assert_allclose(model.inverse_transform(model.transform(X)), X, rtol=0, atol=1e-9)


def test_gram_drops_unresolvable_components() -> None:
    # Noise of 1 nm on 3 cm modes: singular values below sqrt(max(N, D) eps) s_max cannot be
    # resolved through the Gram matrix and are dropped; what is lost is that noise.
    X = offsets(50, 300, rank=12, noise_m=1e-9, decay=0.3, seed=2)
    model = OffsetPCA(solver="gram").fit(X)
    s = model.singular_values_
    assert model.n_components_ < 49
    assert s[-1] / s[0] > np.sqrt(900 * np.finfo(float).eps)
    residual = model.inverse_transform(model.transform(X)) - X
    assert np.sqrt(np.mean(residual**2)) < 2e-9


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("seed", [0, 3])
def test_matches_sklearn_full_svd(solver: str, seed: int) -> None:
    sklearn_decomposition = pytest.importorskip("sklearn.decomposition")
    X = offsets(seed=seed)
    k = 8  # the exact rank of the signal: randomized is exact up to noise here
    ours = OffsetPCA(k, solver=solver).fit(X)  # type: ignore[arg-type]
    ref = sklearn_decomposition.PCA(k, svd_solver="full").fit(X)
    assert_allclose(ours.explained_variance_, ref.explained_variance_, rtol=1e-6)
    assert_allclose(ours.explained_variance_ratio_, ref.explained_variance_ratio_, rtol=1e-6)
    assert_allclose(ours.mean_, ref.mean_, rtol=0, atol=1e-14)
    # Same subspace: the projectors agree.
    assert_allclose(
        ours.components_.T @ ours.components_, ref.components_.T @ ref.components_, atol=1e-6
    )
    ours_rec = ours.inverse_transform(ours.transform(X))
    ref_rec = ref.inverse_transform(ref.transform(X))
    assert_allclose(ours_rec, ref_rec, rtol=0, atol=1e-9)


def test_matches_sklearn_all_components(X: np.ndarray) -> None:
    sklearn_decomposition = pytest.importorskip("sklearn.decomposition")
    ours = OffsetPCA().fit(X)
    ref = sklearn_decomposition.PCA(svd_solver="full").fit(X)
    k = ours.n_components_
    assert k == X.shape[0] - 1
    assert_allclose(ours.singular_values_, ref.singular_values_[:k], rtol=1e-9)
    # Signs follow scikit-learn's convention, so the components agree row by row.
    assert_allclose(ours.components_[:8], ref.components_[:8], atol=1e-8)


def test_gram_and_randomized_agree(X: np.ndarray) -> None:
    g = OffsetPCA(8, solver="gram").fit(X)
    r = OffsetPCA(8, solver="randomized").fit(X)
    assert_allclose(r.singular_values_, g.singular_values_, rtol=1e-9)
    assert_allclose(r.components_, g.components_, atol=1e-7)
    assert_allclose(r.transform(X), g.transform(X), atol=1e-9)
    eg, er = g.error_curve(X), r.error_curve(X)
    assert_allclose(er["mean_error_mm"], eg["mean_error_mm"], rtol=1e-9)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_memmap_input_gives_identical_results(
    X: np.ndarray, tmp_path, solver: str, dtype: type
) -> None:
    Xd = X.astype(dtype)
    mm = np.lib.format.open_memmap(tmp_path / "X.npy", mode="w+", dtype=dtype, shape=X.shape)
    mm[:] = Xd
    mm.flush()
    mm = np.load(tmp_path / "X.npy", mmap_mode="r")
    a = OffsetPCA(6, solver=solver, block_size=300).fit(Xd)  # type: ignore[arg-type]
    b = OffsetPCA(6, solver=solver, block_size=300).fit(mm)  # type: ignore[arg-type]
    assert_array_equal(a.components_, b.components_)
    assert_array_equal(a.mean_, b.mean_)
    assert_array_equal(a.transform(Xd), b.transform(mm))
    assert_array_equal(a.error_curve(Xd)["mean_error_mm"], b.error_curve(mm)["mean_error_mm"])


@pytest.mark.parametrize("solver", SOLVERS)
def test_block_size_does_not_change_the_result(X: np.ndarray, solver: str) -> None:
    a = OffsetPCA(6, solver=solver, block_size=3).fit(X)  # type: ignore[arg-type]
    b = OffsetPCA(6, solver=solver, block_size=100_000).fit(X)  # type: ignore[arg-type]
    assert_allclose(a.components_, b.components_, atol=1e-10)
    assert_allclose(a.singular_values_, b.singular_values_, rtol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_error_curve_falls_monotonically(seed: int) -> None:
    X = offsets(seed=seed, noise_m=1e-3)
    model = OffsetPCA().fit(X)
    curve = model.error_curve(X, ks=range(model.n_components_ + 1))
    assert_array_equal(curve["k"], np.arange(model.n_components_ + 1))
    for key in ("mean_error_mm", "rms_error_mm"):
        assert np.all(np.diff(curve[key]) <= 1e-12), key
    assert curve["mean_error_mm"][-1] < 1e-9  # "All PC": exact on training data
    assert np.all(curve["mean_error_mm"] <= curve["rms_error_mm"] + 1e-12)


def test_error_curve_values(X: np.ndarray) -> None:
    model = OffsetPCA(20).fit(X)
    curve = model.error_curve(X, [0, 20, 5])
    assert_array_equal(curve["k"], [0, 5, 20])
    # k = 0 is the distance of every vertex to the mean layer.
    res = (X - X.mean(axis=0)).reshape(X.shape[0], -1, 3)
    assert_allclose(curve["mean_error_mm"][0], np.linalg.norm(res, axis=2).mean() * 1e3)
    # On training data the RMS error follows from the singular values.
    n_vert = X.shape[0] * X.shape[1] // 3
    tail = model.total_variance_ * (X.shape[0] - 1) - np.sum(model.singular_values_[:5] ** 2)
    assert_allclose(curve["rms_error_mm"][1], np.sqrt(tail / n_vert) * 1e3, rtol=1e-8)
    default = model.error_curve(X)
    assert_array_equal(default["k"], [0, 1, 2, 5, 10, 20])


@pytest.mark.parametrize("target", [5.0, 1.0, 0.2])
def test_target_error_picks_smallest_k(X: np.ndarray, target: float) -> None:
    model = OffsetPCA(target_error_mm=target).fit(X)
    k = model.n_components_
    full = OffsetPCA().fit(X)
    curve = full.error_curve(X, range(full.n_components_ + 1))["mean_error_mm"]
    assert curve[k] <= target
    assert k == 0 or curve[k - 1] > target
    assert model.error_curve(X, [k])["mean_error_mm"][0] == pytest.approx(curve[k], rel=1e-9)


def test_target_error_with_randomized_upper_bound(X: np.ndarray) -> None:
    model = OffsetPCA(30, target_error_mm=1.0, solver="randomized").fit(X)
    ref = OffsetPCA(target_error_mm=1.0, solver="gram").fit(X)
    assert model.n_components_ == ref.n_components_


def test_unreachable_target_keeps_all_with_warning(X: np.ndarray) -> None:
    with pytest.warns(UserWarning, match="not reached"):
        model = OffsetPCA(3, target_error_mm=1e-6).fit(X)
    assert model.n_components_ == 3


def test_to_arrays_round_trip(X: np.ndarray, tmp_path) -> None:
    model = OffsetPCA(7, block_size=600, random_state=4).fit(X)
    np.savez(tmp_path / "pca.npz", allow_pickle=False, **model.to_arrays())
    with np.load(tmp_path / "pca.npz", allow_pickle=False) as f:
        loaded = OffsetPCA.from_arrays(dict(f))
    assert (loaded.n_components, loaded.block_size, loaded.random_state) == (7, 600, 4)
    assert loaded.target_error_mm is None and loaded.solver == "auto"
    for name in ("mean_", "components_", "singular_values_", "explained_variance_"):
        assert_array_equal(getattr(loaded, name), getattr(model, name))
    assert loaded.n_components_ == 7 and loaded.solver_ == model.solver_
    assert_array_equal(loaded.transform(X), model.transform(X))


def test_from_arrays_refuses_inconsistent_shapes(X: np.ndarray) -> None:
    arrays = OffsetPCA(4).fit(X).to_arrays()
    arrays["components"] = arrays["components"][:, :-3]
    with pytest.raises(ValidationError, match="components"):
        OffsetPCA.from_arrays(arrays)
    del arrays["mean"]
    with pytest.raises(ValidationError) as info:
        OffsetPCA.from_arrays(arrays)
    assert info.value.field == "mean"


@pytest.mark.parametrize("method", ["transform", "inverse_transform", "error_curve", "to_arrays"])
def test_not_fitted(X: np.ndarray, method: str) -> None:
    model = OffsetPCA(3)
    args = {"transform": (X,), "inverse_transform": (np.zeros((2, 3)),), "error_curve": (X,)}
    with pytest.raises(NotFittedError):
        getattr(model, method)(*args.get(method, ()))


@pytest.mark.parametrize("solver", SOLVERS)
def test_single_frame(solver: str) -> None:
    X = offsets(1, 50)
    with pytest.warns(UserWarning, match="clipped"):
        model = OffsetPCA(3, solver=solver).fit(X)  # type: ignore[arg-type]
    assert model.n_components_ == 0 and model.clipped_
    assert model.components_.shape == (0, 150)
    assert_array_equal(model.mean_, X[0])
    assert model.transform(X).shape == (1, 0)
    assert_array_equal(model.inverse_transform(model.transform(X)), X)
    assert model.error_curve(X)["mean_error_mm"].tolist() == [0.0]
    assert OffsetPCA().fit(X).n_components_ == 0


def test_constant_data_has_no_components() -> None:
    X = np.full((25, 90), 0.1)
    model = OffsetPCA().fit(X)
    assert model.n_components_ == 0
    assert_allclose(model.inverse_transform(model.transform(X)), X, rtol=0, atol=1e-15)
    assert model.total_variance_ < 1e-30
    assert model.explained_variance_ratio_.shape == (0,)


@pytest.mark.parametrize("solver", SOLVERS)
def test_more_components_than_rank_are_clipped(solver: str) -> None:
    X = offsets(30, 100, rank=4, noise_m=0.0)
    with pytest.warns(UserWarning, match="clipped_=True"):
        model = OffsetPCA(12, solver=solver).fit(X)  # type: ignore[arg-type]
    assert model.n_components_ == 4 and model.clipped_
    assert_allclose(model.inverse_transform(model.transform(X)), X, rtol=0, atol=1e-9)
    assert not OffsetPCA(3, solver=solver).fit(X).clipped_  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.parametrize("method", ["fit", "transform"])
def test_non_finite_refused_naming_the_frame(X: np.ndarray, bad: float, method: str) -> None:
    Y = X.copy()
    Y[17, 1000] = bad
    model = OffsetPCA(3, block_size=300)
    if method == "transform":
        model.fit(X)
    with pytest.raises(ValidationError) as info:
        getattr(model, method)(Y)
    assert info.value.field == "X" and info.value.frame == 17
    assert "column 1000" in str(info.value)


def test_non_finite_coefficients_refused(X: np.ndarray) -> None:
    model = OffsetPCA(3).fit(X)
    with pytest.raises(ValidationError, match="'A'"):
        model.inverse_transform(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(ValidationError, match=r"\(N, 3\)"):
        model.inverse_transform(np.zeros((2, 4)))


@pytest.mark.parametrize(
    "bad", [np.zeros(9), np.zeros((4, 10)), np.zeros((0, 9)), np.zeros((3, 9), dtype=complex)]
)
def test_bad_shapes_refused(bad: np.ndarray) -> None:
    with pytest.raises(ValidationError) as info:
        OffsetPCA().fit(bad)
    assert info.value.field == "X"


def test_wrong_width_refused_after_fit(X: np.ndarray) -> None:
    model = OffsetPCA(3).fit(X)
    with pytest.raises(ValidationError, match="1200 columns"):
        model.transform(X[:, :600])


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"n_components": -1}, "n_components"),
        ({"n_components": 2.5}, "n_components"),
        ({"target_error_mm": 0.0}, "target_error_mm"),
        ({"target_error_mm": float("nan")}, "target_error_mm"),
        ({"solver": "arpack"}, "solver"),
        ({"block_size": 2}, "block_size"),
        ({"random_state": -3}, "random_state"),
        ({"solver": "randomized"}, "n_components"),
    ],
)
def test_bad_hyper_parameters_refused_in_fit(X: np.ndarray, params: dict, field: str) -> None:
    model = OffsetPCA(**params)  # stored untouched: no error yet
    for key, value in params.items():
        assert getattr(model, key) is value
    with pytest.raises(ValidationError) as info:
        model.fit(X)
    assert info.value.field == field


def test_randomized_is_seeded(X: np.ndarray) -> None:
    a = OffsetPCA(12, solver="randomized", random_state=5).fit(X)
    b = OffsetPCA(12, solver="randomized", random_state=5).fit(X)
    assert_array_equal(a.components_, b.components_)


def test_fit_returns_self(X: np.ndarray) -> None:
    model = OffsetPCA(2)
    assert model.fit(X) is model
    assert model.solver_ == "gram32"


def test_randomized32_error_within_one_percent_of_the_exact_solver() -> None:
    """The float32 span with the float64 Rayleigh-Ritz step: the issue's budget, on a slowly
    decaying spectrum where the span matters (40 modes, k = 12)."""
    X = offsets(n_frames=400, n_vertices=300, rank=40, decay=0.93, seed=4)
    exact = OffsetPCA(12, solver="gram").fit(X)
    mixed = OffsetPCA(12, solver="randomized32").fit(X)
    assert mixed.solver_ == "randomized32"
    e_exact = exact.error_curve(X, [12])["mean_error_mm"][0]
    e_mixed = mixed.error_curve(X, [12])["mean_error_mm"][0]
    assert e_mixed <= 1.01 * e_exact  # (the mean of norms may even fall a little below)
    V = mixed.components_
    assert_allclose(V @ V.T, np.eye(12), rtol=0, atol=1e-12)
    assert_allclose(mixed.singular_values_, exact.singular_values_, rtol=1e-3)
    # the coefficients are the exact projection onto the components found
    assert_allclose(OffsetPCA(12, solver="randomized32").fit_transform(X), mixed.transform(X),
                    rtol=0, atol=1e-12)


def test_auto_takes_randomized32_for_many_frames_in_memory_only(tmp_path) -> None:  # type: ignore[no-untyped-def]
    X = offsets(n_frames=500, n_vertices=50, rank=6, seed=2)
    assert OffsetPCA(6).fit(X).solver_ == "randomized32"
    assert OffsetPCA(6).fit(X[:40]).solver_ == "gram32"  # few frames: the Gram product
    assert OffsetPCA().fit(X).solver_ == "gram"  # every component: exact
    mm = np.lib.format.open_memmap(tmp_path / "x.npy", mode="w+", dtype=np.float64,
                                   shape=X.shape)
    mm[:] = X
    assert OffsetPCA(6).fit(mm).solver_ == "gram"  # no float32 copy of a memory map
    assert OffsetPCA(6).fit(mm[:40]).solver_ == "gram"


@pytest.mark.parametrize("solver", ["gram32", "randomized32"])
def test_float32_solvers_match_the_exact_solver(solver: str) -> None:
    """The float32 products with the float64 eigenproblem or SVD: the same error (within the
    issue's 1 %), the same singular values to float32's resolution, orthonormal components,
    and the exact projection as coefficients, on a slowly decaying spectrum."""
    X = offsets(n_frames=400, n_vertices=300, rank=40, decay=0.93, seed=4)
    exact = OffsetPCA(12, solver="gram").fit(X)
    fast = OffsetPCA(12, solver=solver).fit(X)  # type: ignore[arg-type]
    assert fast.solver_ == solver
    e_exact = exact.error_curve(X, [12])["mean_error_mm"][0]
    assert fast.error_curve(X, [12])["mean_error_mm"][0] <= 1.01 * e_exact
    assert_allclose(fast.components_ @ fast.components_.T, np.eye(12), rtol=0, atol=1e-12)
    assert_allclose(fast.singular_values_, exact.singular_values_, rtol=1e-3)
    assert_allclose(fast.mean_, exact.mean_, rtol=0, atol=1e-15)
    assert fast.total_variance_ == pytest.approx(exact.total_variance_, rel=1e-9)
    assert_allclose(OffsetPCA(12, solver=solver).fit_transform(X), fast.transform(X),  # type: ignore[arg-type]
                    rtol=0, atol=1e-12)


def test_gram32_singular_values_to_float32_resolution() -> None:
    X = offsets(n_frames=150, n_vertices=2000, rank=40, decay=0.93, seed=6)
    exact = OffsetPCA(20, solver="gram").fit(X)
    fast = OffsetPCA(20, solver="gram32").fit(X)
    assert_allclose(fast.singular_values_, exact.singular_values_, rtol=1e-4)
    # the same subspace: the projectors agree
    assert_allclose(fast.components_.T @ fast.components_,
                    exact.components_.T @ exact.components_, atol=1e-5)


@pytest.mark.parametrize("solver", ["gram32", "randomized32"])
def test_float32_solvers_hand_over_what_float32_cannot_resolve(solver: str) -> None:
    """Singular values spread over five decades (the k-th below 1e-3 of the largest), or more
    components than the data hold: the float64 solver runs instead, and says so."""
    wide = offsets(300, 300, rank=12, noise_m=1e-9, decay=0.3, seed=2)
    model = OffsetPCA(11, solver=solver).fit(wide)  # type: ignore[arg-type]
    assert model.solver_ == {"gram32": "gram", "randomized32": "randomized"}[solver]
    assert_allclose(model.singular_values_,
                    OffsetPCA(11, solver="gram").fit(wide).singular_values_, rtol=1e-5)
    with pytest.warns(UserWarning, match="clipped_=True"):
        small = OffsetPCA(12, solver=solver).fit(offsets(10, 100, rank=4, noise_m=0.0))  # type: ignore[arg-type]
    assert small.n_components_ == 4 and small.solver_ in ("gram", "randomized")


@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.parametrize("solver", ["gram32", "randomized32"])
def test_float32_solvers_refuse_non_finite_values_naming_the_frame(bad: float,
                                                                   solver: str) -> None:
    Y = offsets(n_frames=200, n_vertices=400)
    Y[17, 1000] = bad
    with pytest.raises(ValidationError) as info:
        OffsetPCA(3, solver=solver).fit(Y)  # type: ignore[arg-type]
    assert info.value.frame == 17 and "column 1000" in str(info.value)
