"""The PCA subspace of the offset clothing layer (paper §3.2, §4.2, Table 1, Fig. 3).

Each frame's offsets, stacked, are one vector ``d`` of length ``D = 3 * n_C``; the ``N`` frames of
all training sequences form a matrix ``X`` of shape ``(N, D)``. :class:`OffsetPCA` reduces it to
``k`` coefficients per frame and reports the paper's error curve: the mean vertex position error
in millimetres against the number of components.

Frames are few and dimensions many (``N`` of 100 to 5,000, ``D`` of 20,000 to 80,000), and ``X``
may be a memory map larger than memory. Both solvers therefore only read ``X`` by column blocks,
subtracting the mean on the fly; no centred copy of ``X`` ever exists:

``"gram"``
    Exact. Pass 1 accumulates the centred Gram matrix ``G = X_c X_cᵀ`` (``N × N``) over column
    blocks; ``G = U Λ Uᵀ`` by ``scipy.linalg.eigh``; pass 2 forms the components
    ``V = Λ^{-1/2} Uᵀ X_c`` block by block. Peak memory is about one block, ``N²`` and ``k·D``.
    The Gram matrix squares the condition number: an eigenvalue ``λ`` of ``G`` carries an absolute
    error of about ``eps·λ_max``, so eigenvalues below ``max(N, D)·eps·λ_max`` (singular values
    below ``sqrt(max(N, D)·eps)·σ_max``, 2.6e-6·σ_max for ``D = 30,000``) cannot be resolved and
    are dropped as degenerate. The components of the smallest kept eigenvalues lose orthogonality
    in proportion to ``eps·λ_max/λ``; when that could exceed 1e-13 they are
    re-orthonormalised (Cholesky QR), so ``components_`` is always orthonormal to ~1e-13.
``"randomized"``
    Randomized subspace iteration (Halko, Martinsson and Tropp 2011, Algorithm 4.4) with
    ``k + 10`` probe vectors, the basis re-conditioned by pivoted LU after every product with
    ``X_c`` or ``X_cᵀ`` and orthonormalised by QR at the end; each product is one pass over
    ``X``. For large ``N`` when only ``k ≪ N`` components are
    wanted.
``"randomized32"``
    Randomized range finding in float32 for many frames (``N`` well above ``k``): one float32
    copy of the centred ``X`` (half its size), ``l = k + 50`` probe vectors from a sparse sign
    sketch (about one addition per entry of ``X``, :func:`_sketch`) and no power iteration
    (Halko et al. Algorithm 4.1: the wide oversampling replaces scikit-learn's 7 float64 power
    iterations), then the Rayleigh-Ritz step ``B = Qᵀ X_c`` in float32 and the small
    eigenproblem of ``B Bᵀ`` in float64. One float32 product over ``X`` in all. The
    components are orthonormal in float64 and span ``Q``'s best ``k`` directions; float32
    rounding perturbs them by ~1e-7 of ``σ_max``, far below what the error curve resolves: the
    mean vertex error stays within 1 % of the exact solver's (on ``bench_pca``'s cloth-like
    2,000 × 30,000 matrix, k = 40: 1.00015-1.00024x over three seeds;
    ``tests/clothlayer/test_subspace.py``).
``"gram32"``
    The Gram route in float32 for few frames: ``G = X_c X_cᵀ`` and the components
    ``Λ^{-1/2} Uᵀ X_c`` as float32 products over the float32 copy of ``X_c``, the eigenproblem
    in float64, the components re-orthonormalised in float64 (Cholesky QR). Singular values to
    ~1e-5 relative (5e-6 measured at 175 × 30,006), mean vertex error 1.000001x the exact one.
    Both float32 solvers hand over to the float64 ones (``"gram"``, ``"randomized"``) when the
    ``k``-th singular value is below ``1e-3 σ_max`` (float32 would not resolve it) or the data
    hold fewer than ``k`` components; ``solver_`` names the solver that ran. Neither forms the
    training coefficients unless asked (:meth:`OffsetPCA.fit_transform`, ``target_error_mm``):
    they are then the exact float64 projection onto the components, one more pass.
``"auto"``
    ``"gram"`` when every component is wanted (``n_components=None``); for a given ``k`` and
    ``X`` in memory, ``"gram32"`` for few frames and ``"randomized32"`` for many; for a memory
    map, ``"gram"`` unless ``N`` is large (see :func:`_choose_solver`).

scikit-learn is not needed: its ``PCA`` wants the whole centred matrix in memory.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Sequence
from typing import Any, Literal

import numpy as np
import scipy.linalg

from clothlayer.errors import NotFittedError, ValidationError
from clothlayer.typed import FloatArray

Solver = Literal["auto", "gram", "randomized", "randomized32", "gram32"]

_SOLVERS = ("auto", "gram", "randomized", "randomized32", "gram32")
_EPS = float(np.finfo(np.float64).eps)
#: Offsets are in metres; the error curve is reported in millimetres like the paper's Table 1.
_MM_PER_M = 1000.0
#: Extra random probe vectors of the randomized solver (Halko et al. §4.2 suggest 5-10).
_OVERSAMPLES = 10
#: Power iterations of the randomized solver: scikit-learn's rule (7 for k < 10% of min(N, D),
#: else 4), so that both reach the same reconstruction error on slowly decaying spectra.
_POWER_ITERATIONS_SMALL_K = 7
_POWER_ITERATIONS_LARGE_K = 4
#: The Gram route's components lose orthogonality by about eps·λ_max/λ_min (measured: 1.5e-10
#: for a predicted 2.9e-10); above this predicted loss they are re-orthonormalised by Cholesky QR,
#: which costs k²·D more flops (negligible for k = 40, about a second Gram product for k = N).
_ORTHO_LOSS_TOL = 1e-13
#: ``"auto"`` uses the exact Gram solver up to this many frames: below it the N² D Gram product
#: costs no more than the 2q + 3 passes of the randomized solver. Measured at D = 30,000, k = 40
#: on 2 shared cores: Gram 2.0 s vs randomized 7.5 s at N = 2,000; 75 s vs 32 s at N = 5,000.
_AUTO_GRAM_MAX_FRAMES = 3000


#: Probe vectors beyond ``k`` and float32 power iterations of ``"randomized32"``: on
#: ``bench_pca``'s 2,000 × 30,000 matrix (k = 40, the sketch of :func:`_sketch`, seeds 0-2)
#: the mean vertex error over the exact one was 1.0037-1.0063 with 30 probes and no
#: iteration, 1.0005-1.0013 with 40, 1.00015-1.00024 with 50, 1.00002-1.00004 with 60 (the
#: same at 1,000 × 30,000). 50 keeps 40 times the issue's 1 % in hand; a power iteration
#: would cost two more products over ``X`` where more probes cost a part of one.
_OVERSAMPLES_32 = 50
_POWER_ITERATIONS_32 = 0
#: ``"randomized32"``'s sparse sketch has about this many buckets per probe vector
#: (:func:`_sketch`): enough that the Gaussian mixing them sees many independent sums.
_SKETCH_BUCKETS_PER_PROBE = 4
#: ``"auto"`` takes ``"gram32"`` up to this many frames per probe vector of ``"randomized32"``:
#: the Gram product costs ``N / 2`` multiply-adds per entry of ``X``, the randomized solver
#: ``l`` and the passes of its sketch, about ``2 l`` in all.
_GRAM32_FRAMES_PER_PROBE = 4
#: The float32 solvers hand over to the float64 ones when the ``k``-th singular value is below
#: this share of the largest: float32's rounding of the products (~1e-7 relative, growing with
#: the square of ``σ_max / σ_k`` in the Gram route: 5e-6 of ``σ_k`` at a ratio of 9e-3) would
#: then no longer be far below the singular value.
_FLOAT32_MIN_RATIO = 1e-3


def _choose_solver(n_frames: int, n_components: int | None, in_memory: bool = False
                   ) -> Literal["gram", "randomized", "randomized32", "gram32"]:
    """Pick the solver of ``solver="auto"``.

    The exact Gram solver needs all components when ``n_components`` is None. For a given
    ``k`` and ``X`` in memory the float32 solvers (they hold a float32 copy of ``X``, so not
    for a memory map): ``"gram32"`` while its ``N / 2`` multiply-adds per entry of ``X`` cost
    no more than ``"randomized32"``'s ``2 l`` (``l = k + 50`` probes; its sketch, its
    product ``Qᵀ X_c`` and its passes over ``X``), that is up to
    ``N = 4 l``. A memory map: the exact Gram solver while ``N`` is small or ``k`` a sizeable
    fraction of it, beyond that the streamed randomized solver, whose cost grows with
    ``N·D·k`` instead of ``N²·D``.
    """
    if n_components is None:
        return "gram"
    if in_memory:
        if n_frames <= _GRAM32_FRAMES_PER_PROBE * (n_components + _OVERSAMPLES_32):
            return "gram32"
        return "randomized32"
    if n_frames <= _AUTO_GRAM_MAX_FRAMES or 4 * (n_components + _OVERSAMPLES) >= n_frames:
        return "gram"
    return "randomized"


class OffsetPCA:
    """PCA of offset vectors, exact or randomized, streamed over column blocks.

    Parameters
    ----------
    n_components : int or None, default None
        Number of components ``k`` to keep. None keeps every non-degenerate component (the
        paper's "All PC"). A value above the rank of the centred data is clipped to the rank,
        with ``clipped_`` set and a warning. With ``target_error_mm`` it is the largest ``k``
        allowed.
    target_error_mm : float or None, default None
        Keep the smallest ``k`` whose mean vertex position error on the training data is at most
        this many millimetres (see :meth:`fit` for how it is searched).
    solver : {"auto", "gram", "randomized", "randomized32", "gram32"}, default "auto"
        See the module docstring. ``"randomized"``, ``"randomized32"`` and ``"gram32"`` need
        ``n_components``.
    block_size : int, default 8192
        Columns of ``X`` read at a time (rounded down to a multiple of 3 so a block holds whole
        vertices). A block of ``N × block_size`` float64 is the largest temporary.
    random_state : int or None, default 0
        Seed of the randomized solver's probe vectors; None draws fresh entropy.

    Attributes
    ----------
    mean_ : (D,) float64
        Mean offset vector of the training frames.
    components_ : (k, D) float64
        Orthonormal principal directions, by decreasing singular value. The sign of each row is
        fixed so that its entry of largest magnitude is positive (as scikit-learn does).
    singular_values_ : (k,) float64
        Singular values of the centred training matrix.
    explained_variance_ : (k,) float64
        ``singular_values_**2 / (N - 1)``.
    explained_variance_ratio_ : (k,) float64
        ``explained_variance_`` over the total variance (0 for constant data).
    total_variance_ : float
        Sum of the variances of all ``D`` coordinates.
    n_components_ : int
        ``k``, the number of components kept.
    n_samples_ : int
        ``N``, the number of training frames.
    n_features_ : int
        ``D``.
    solver_ : {"gram", "randomized", "randomized32", "gram32"}
        The solver that ran.
    clipped_ : bool
        True when ``n_components`` asked for more components than the data hold.

    Notes
    -----
    ``N = 1`` or constant data give zero components: every frame is reconstructed as the mean.
    """

    def __init__(
        self,
        n_components: int | None = None,
        *,
        target_error_mm: float | None = None,
        solver: Solver = "auto",
        block_size: int = 8192,
        random_state: int | None = 0,
    ) -> None:
        self.n_components = n_components
        self.target_error_mm = target_error_mm
        self.solver = solver
        self.block_size = block_size
        self.random_state = random_state

    # ------------------------------------------------------------------ fitting

    def fit(self, X: FloatArray) -> OffsetPCA:
        """Fit the subspace to the training offsets.

        Parameters
        ----------
        X : (N, D) float
            Offset vectors, one frame per row, ``D = 3 * n_C``, in metres. May be an
            ``np.memmap``; it is read by column blocks and never copied whole.

        Returns
        -------
        OffsetPCA
            ``self``.

        Raises
        ------
        ValidationError
            A bad hyper-parameter, a bad shape, or a NaN/infinite value (naming the frame).

        Notes
        -----
        With ``target_error_mm``, the root-mean-square vertex error, which is computed from the
        singular values and bounds the mean vertex error from above, gives the first ``k`` that
        certainly meets the target; the mean error itself is then bisected below it, one
        streamed pass per step. The result meets the target and ``k - 1`` does not. (The mean of
        per-vertex norms falls with ``k`` in practice but, unlike the RMS error, is not
        guaranteed to.)
        """
        self._fit(X, need_coefficients=False)
        return self

    def fit_transform(self, X: FloatArray) -> FloatArray:
        """Fit, then return the training coefficients.

        Parameters
        ----------
        X : (N, D) float
            As in :meth:`fit`.

        Returns
        -------
        (N, k) float64
            PCA coefficients of the training frames (equal to ``fit(X).transform(X)``).
        """
        coef = self._fit(X)
        assert coef is not None
        return coef

    def _fit(self, X: FloatArray, need_coefficients: bool = True) -> FloatArray | None:
        self._validate_hyper_parameters()
        X = _as_offsets(X, "X")
        n_frames, n_features = X.shape
        block = _block_columns(self.block_size)
        k_req = self.n_components
        solver = self.solver
        if solver == "auto":
            solver = _choose_solver(n_frames, k_req, in_memory=not isinstance(X, np.memmap))
        if solver in ("randomized", "randomized32", "gram32") and k_req is None:
            raise ValidationError(
                "solver='randomized' needs n_components (with target_error_mm, as the largest "
                "k allowed); use solver='gram' to keep all components",
                field="n_components",
                value=k_req,
            )

        # the coefficients the float32 solvers and the randomized one form only when used
        need_coefficients = need_coefficients or self.target_error_mm is not None
        fitted: _Fitted | None = None
        if solver in ("gram32", "randomized32"):
            assert k_req is not None
            fit32 = _fit_gram32 if solver == "gram32" else _fit_randomized32
            fitted = fit32(X, block, k_req, self.random_state, need_coefficients)
            if fitted is None:  # float32 would not resolve the k-th component: float64
                solver = "gram" if solver == "gram32" else "randomized"
        if fitted is not None:
            pass
        elif solver == "gram":
            fitted = _fit_gram(X, block, None if self.target_error_mm is not None else k_req)
        else:
            assert k_req is not None
            fitted = _fit_randomized(X, block, k_req, self.random_state, need_coefficients)
        mean, coef, comps, sing, total_ss = fitted

        n_found = sing.shape[0]
        if self.target_error_mm is not None:
            k_max = n_found if k_req is None else min(k_req, n_found)
            k = self._search_target(X, block, mean, coef, comps, sing, total_ss, k_max)
            clipped = False
        else:
            k = n_found if k_req is None else min(k_req, n_found)
            clipped = k_req is not None and k_req > n_found
            if clipped:
                warnings.warn(
                    f"n_components={k_req} exceeds the {n_found} non-degenerate components of "
                    f"the centred data ({n_frames} frames); keeping {n_found} (clipped_=True)",
                    stacklevel=3,
                )

        coef = None if coef is None else coef[:, :k]
        comps, sing = comps[:k], sing[:k]
        comps, coef = _fix_signs(comps, coef)
        dof = max(n_frames - 1, 1)
        self.mean_ = mean
        self.components_ = comps
        self.singular_values_ = sing
        self.explained_variance_ = sing**2 / dof
        self.total_variance_ = float(total_ss / dof)
        self.explained_variance_ratio_ = (
            self.explained_variance_ / self.total_variance_
            if self.total_variance_ > 0
            else np.zeros_like(self.explained_variance_)
        )
        self.n_components_ = int(k)
        self.n_samples_ = int(n_frames)
        self.n_features_ = int(n_features)
        self.solver_ = str(solver)
        self.clipped_ = bool(clipped)
        return coef

    def _search_target(
        self,
        X: FloatArray,
        block: int,
        mean: FloatArray,
        coef: FloatArray | None,
        comps: FloatArray,
        sing: FloatArray,
        total_ss: float,
        k_max: int,
    ) -> int:
        """Smallest ``k ≤ k_max`` meeting ``target_error_mm`` (bisection, see :meth:`fit`)."""
        assert self.target_error_mm is not None
        target = float(self.target_error_mm)
        n_vertices = X.shape[0] * (X.shape[1] // 3)
        tail = np.maximum(total_ss - np.concatenate([[0.0], np.cumsum(sing[:k_max] ** 2)]), 0.0)
        rms_mm = np.sqrt(tail / n_vertices) * _MM_PER_M
        meets = np.flatnonzero(rms_mm <= target)
        hi = int(meets[0]) if meets.size else k_max

        assert coef is not None

        def mean_error(k: int) -> float:
            return float(_error_pass(X, block, mean, coef, comps, [k])[0][0])

        if hi == k_max and not meets.size and mean_error(hi) > target:
            warnings.warn(
                f"target_error_mm={target} is not reached with the {k_max} components "
                "available; keeping them all",
                stacklevel=4,
            )
            return k_max
        lo = -1  # invariant: error(lo) > target (k = -1 stands for "none"), error(hi) <= target
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if mean_error(mid) <= target:
                hi = mid
            else:
                lo = mid
        return hi

    def _validate_hyper_parameters(self) -> None:
        k = self.n_components
        if k is not None and (
            isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0
        ):
            raise ValidationError(
                "n_components must be None or an integer >= 0", field="n_components", value=k
            )
        t = self.target_error_mm
        if t is not None and (
            isinstance(t, bool)
            or not isinstance(t, int | float | np.floating | np.integer)
            or not math.isfinite(float(t))
            or float(t) <= 0
        ):
            raise ValidationError(
                "target_error_mm must be None or a finite number > 0",
                field="target_error_mm",
                value=t,
            )
        if self.solver not in _SOLVERS:
            raise ValidationError(
                f"solver must be one of {_SOLVERS}", field="solver", value=self.solver
            )
        b = self.block_size
        if isinstance(b, bool) or not isinstance(b, int | np.integer) or b < 3:
            raise ValidationError(
                "block_size must be an integer >= 3", field="block_size", value=b
            )
        r = self.random_state
        if r is not None and (
            isinstance(r, bool) or not isinstance(r, int | np.integer) or r < 0
        ):
            raise ValidationError(
                "random_state must be None or an integer >= 0", field="random_state", value=r
            )

    # ------------------------------------------------------------------ using

    def transform(self, X: FloatArray) -> FloatArray:
        """Project offset vectors onto the subspace.

        Parameters
        ----------
        X : (N, D) float
            Offset vectors (may be a memmap; read by column blocks).

        Returns
        -------
        (N, k) float64
            Coefficients ``(X - mean_) @ components_.T``.
        """
        self._check_fitted()
        X = self._check_features(X)
        return _project(X, _block_columns(self.block_size), self.mean_, self.components_)

    def inverse_transform(self, A: FloatArray) -> FloatArray:
        """Offset vectors from coefficients.

        Parameters
        ----------
        A : (N, k) float
            Coefficients, ``k = n_components_``.

        Returns
        -------
        (N, D) float64
            ``A @ components_ + mean_``.
        """
        self._check_fitted()
        A = np.asarray(A, dtype=np.float64)
        if A.ndim != 2 or A.shape[1] != self.n_components_:
            raise ValidationError(
                f"coefficients must have shape (N, {self.n_components_})",
                field="A",
                value=A.shape,
            )
        _check_finite(A, "A")
        out: FloatArray = A @ self.components_
        out += self.mean_
        return out

    def error_curve(self, X: FloatArray, ks: Sequence[int] | None = None) -> dict[str, Any]:
        """Reconstruction error against the number of components (Table 1, Fig. 3).

        For each ``k``, every frame is projected onto the first ``k`` components and
        reconstructed; the error of a vertex is the Euclidean norm of its 3-vector residual.

        Parameters
        ----------
        X : (N, D) float
            Offset vectors in metres (the training data for the paper's table).
        ks : sequence of int or None
            Numbers of components, each in ``[0, n_components_]``. None takes
            0, 1, 2, 5, 10, 20, 40, 50, 100, 200, 500, ... below ``n_components_``, and
            ``n_components_`` itself ("All PC").

        Returns
        -------
        dict
            ``"k"``: (m,) int64, sorted and unique; ``"mean_error_mm"``: (m,) float64, the mean
            over frames and vertices of the vertex error (the paper's measure);
            ``"rms_error_mm"``: (m,) float64, its root mean square (which, on training data,
            never increases with ``k``); ``"max_error_mm"``: (m,) float64.
        """
        self._check_fitted()
        X = self._check_features(X)
        k_all = self.n_components_
        if ks is None:
            grid = [0, 1, 2, 5, 10, 20, 40, 50]
            step = 100
            while step < k_all:
                grid += [step, 2 * step, 5 * step]
                step *= 10
            k_arr = np.array([k for k in grid if k < k_all] + [k_all], dtype=np.int64)
        else:
            k_arr = np.asarray(ks)
            if (
                k_arr.ndim != 1
                or k_arr.size == 0
                or k_arr.dtype.kind not in "iu"
                or k_arr.min() < 0
                or k_arr.max() > k_all
            ):
                raise ValidationError(
                    f"ks must be a non-empty sequence of integers in [0, {k_all}]",
                    field="ks",
                    value=list(ks),
                )
        k_arr = np.unique(k_arr.astype(np.int64))
        block = _block_columns(self.block_size)
        coef = _project(X, block, self.mean_, self.components_)
        mean_mm, rms_mm, max_mm = _error_pass(
            X, block, self.mean_, coef, self.components_, k_arr.tolist()
        )
        return {
            "k": k_arr,
            "mean_error_mm": mean_mm,
            "rms_error_mm": rms_mm,
            "max_error_mm": max_mm,
        }

    # ------------------------------------------------------------------ persistence

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The fitted model as plain arrays (for ``np.savez(..., allow_pickle=False)``).

        Returns
        -------
        dict of str to ndarray
            Fitted arrays plus the hyper-parameters as 0-d arrays (None stored as -1 or NaN).
        """
        self._check_fitted()
        return {
            "mean": self.mean_.copy(),
            "components": self.components_.copy(),
            "singular_values": self.singular_values_.copy(),
            "total_variance": np.array(self.total_variance_, dtype=np.float64),
            "n_samples": np.array(self.n_samples_, dtype=np.int64),
            "clipped": np.array(self.clipped_, dtype=np.bool_),
            "solver_used": np.array(self.solver_),
            "param_n_components": np.array(
                -1 if self.n_components is None else int(self.n_components), dtype=np.int64
            ),
            "param_target_error_mm": np.array(
                np.nan if self.target_error_mm is None else float(self.target_error_mm),
                dtype=np.float64,
            ),
            "param_solver": np.array(str(self.solver)),
            "param_block_size": np.array(int(self.block_size), dtype=np.int64),
            "param_random_state": np.array(
                -1 if self.random_state is None else int(self.random_state), dtype=np.int64
            ),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> OffsetPCA:
        """Rebuild a fitted model from :meth:`to_arrays` output (e.g. a loaded ``.npz``).

        Parameters
        ----------
        arrays : mapping of str to ndarray
            As returned by :meth:`to_arrays`.

        Returns
        -------
        OffsetPCA
            A fitted estimator.

        Raises
        ------
        ValidationError
            A missing key, or arrays whose shapes disagree or hold non-finite values.
        """

        def get(key: str) -> np.ndarray:
            if key not in arrays:
                raise ValidationError("stored PCA model lacks an array", field=key)
            return np.asarray(arrays[key])

        n_comp = int(get("param_n_components"))
        target = float(get("param_target_error_mm"))
        seed = int(get("param_random_state"))
        model = cls(
            None if n_comp < 0 else n_comp,
            target_error_mm=None if math.isnan(target) else target,
            solver=str(get("param_solver")),  # type: ignore[arg-type]
            block_size=int(get("param_block_size")),
            random_state=None if seed < 0 else seed,
        )
        model._validate_hyper_parameters()
        mean = np.array(get("mean"), dtype=np.float64)
        comps = np.array(get("components"), dtype=np.float64)
        sing = np.array(get("singular_values"), dtype=np.float64)
        if mean.ndim != 1 or mean.shape[0] % 3 or mean.shape[0] == 0:
            raise ValidationError("mean must have shape (3 n_C,)", field="mean", value=mean.shape)
        if comps.ndim != 2 or comps.shape[1] != mean.shape[0]:
            raise ValidationError(
                f"components must have shape (k, {mean.shape[0]})",
                field="components",
                value=comps.shape,
            )
        if sing.shape != (comps.shape[0],):
            raise ValidationError(
                f"singular_values must have shape ({comps.shape[0]},)",
                field="singular_values",
                value=sing.shape,
            )
        for name, arr in (("mean", mean), ("components", comps), ("singular_values", sing)):
            _check_finite(arr, name)
        n_samples = int(get("n_samples"))
        dof = max(n_samples - 1, 1)
        model.mean_ = mean
        model.components_ = comps
        model.singular_values_ = sing
        model.explained_variance_ = sing**2 / dof
        model.total_variance_ = float(get("total_variance"))
        model.explained_variance_ratio_ = (
            model.explained_variance_ / model.total_variance_
            if model.total_variance_ > 0
            else np.zeros_like(sing)
        )
        model.n_components_ = int(comps.shape[0])
        model.n_samples_ = n_samples
        model.n_features_ = int(mean.shape[0])
        model.solver_ = str(get("solver_used"))
        model.clipped_ = bool(get("clipped"))
        return model

    # ------------------------------------------------------------------ checks

    def _check_fitted(self) -> None:
        if not hasattr(self, "components_"):
            raise NotFittedError(
                "this OffsetPCA is not fitted yet; call fit(X) first", field="components_"
            )

    def _check_features(self, X: FloatArray) -> FloatArray:
        X = _as_offsets(X, "X", check_values=False)
        if X.shape[1] != self.n_features_:
            raise ValidationError(
                f"X must have {self.n_features_} columns like the training offsets",
                field="X",
                value=X.shape,
            )
        return X


# ---------------------------------------------------------------------- helpers


#: ``mean (D,), coefficients (N, r) or None (not formed), components (r, D), singular values
#: (r,), total sum of squares of the centred data``.
_Fitted = tuple[FloatArray, FloatArray | None, FloatArray, FloatArray, float]


def _as_offsets(X: Any, field: str, *, check_values: bool = False) -> FloatArray:
    """``X`` as a 2-D real array without copying arrays and memmaps (values are checked per
    block as they are read)."""
    if not isinstance(X, np.ndarray):
        try:
            X = np.asarray(X, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValidationError(
                "offsets must be a numeric (N, D) array", field=field, value=type(X).__name__
            ) from exc
    if X.dtype.kind not in "fiu":
        raise ValidationError(
            "offsets must be a real numeric array", field=field, value=str(X.dtype)
        )
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 3 or X.shape[1] % 3:
        raise ValidationError(
            "offsets must have shape (N, 3 n_C) with N >= 1 frames and n_C >= 1 vertices",
            field=field,
            value=X.shape,
        )
    if check_values:
        _check_finite(X, field)
    return X


def _check_finite(arr: FloatArray, field: str, col0: int = 0) -> None:
    """Raise naming the first frame (row) holding a NaN or infinity."""
    ok = np.isfinite(arr)
    if not ok.all():
        bad = np.argwhere(~ok)[0]
        frame = int(bad[0]) if arr.ndim == 2 else None
        col = int(bad[-1]) + col0
        raise ValidationError(
            f"{field} holds a non-finite value at column {col}",
            field=field,
            frame=frame,
            value=float(arr[tuple(bad)]),
        )


def _block_columns(block_size: int) -> int:
    return max(3, int(block_size) - int(block_size) % 3)


def _blocks(X: FloatArray, block: int) -> Iterator[tuple[slice, FloatArray]]:
    """Yield ``(columns, X[:, columns] as a fresh float64 array)``, checking values."""
    n_features = X.shape[1]
    for j0 in range(0, n_features, block):
        cols = slice(j0, min(j0 + block, n_features))
        xb = np.array(X[:, cols], dtype=np.float64, order="C")
        _check_finite(xb, "X", col0=j0)
        yield cols, xb


def _views(X: FloatArray, block: int, *, check: bool) -> Iterator[tuple[slice, FloatArray]]:
    """Yield ``(columns, X[:, columns])`` as views: float64 input is not copied, and is then read
    whole (a view of a memmap only maps pages; unless ``check``, which allocates a mask per
    block). Products with the centred block are formed as
    ``X_b @ M - 1 (mean_b @ M)``, which avoids a copy per block and per pass; the cancellation
    costs eps·|mean|/|X_c| in relative accuracy, negligible for offsets."""
    n_features = X.shape[1]
    if X.dtype == np.float64 and not check:
        block = n_features  # a view costs no memory: one BLAS call per product, as in-core
    for j0 in range(0, n_features, block):
        cols = slice(j0, min(j0 + block, n_features))
        xv = X[:, cols]
        if xv.dtype != np.float64:
            xv = xv.astype(np.float64)
        if check:
            _check_finite(xv, "X", col0=j0)
        yield cols, xv


def _fit_gram(
    X: FloatArray, block: int, k: int | None
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """Exact PCA through the centred Gram matrix; see the module docstring.

    Returns ``mean (D,), coefficients (N, r), components (r, D), singular values (r,),
    total sum of squares of the centred data``, with ``r ≤ k`` non-degenerate components.
    """
    n_frames, n_features = X.shape
    mean = np.empty(n_features)
    gram = np.zeros((n_frames, n_frames))
    raw_ss = 0.0
    for cols, xb in _blocks(X, block):
        raw_ss += float(np.vdot(xb, xb))
        mean[cols] = _centre_in_place(xb)
        gram += xb @ xb.T  # numpy calls BLAS syrk for a @ a.T
    total_ss = float(np.trace(gram))

    n_keep = n_frames if k is None else min(k, n_frames)
    if n_keep == 0 or total_ss <= 0.0:
        return mean, np.zeros((n_frames, 0)), np.zeros((0, n_features)), np.zeros(0), total_ss
    evals, evecs = scipy.linalg.eigh(
        gram, subset_by_index=[n_frames - n_keep, n_frames - 1], overwrite_a=True
    )
    evals, evecs = evals[::-1], evecs[:, ::-1]
    keep = evals > _degenerate_eigenvalue(evals[0], raw_ss, n_frames, n_features)
    evals, evecs = evals[keep], evecs[:, keep]
    sing = np.sqrt(evals)
    if sing.size == 0:
        return mean, np.zeros((n_frames, 0)), np.zeros((0, n_features)), sing, total_ss

    # Pass 2: V = Λ^{-1/2} Uᵀ X_c, one column block at a time.
    scaled = evecs / sing  # (N, r)
    comps = np.empty((sing.size, n_features))
    # Uᵀ1 ≈ 0 for the centred Gram matrix, so the mean term is a tiny correction.
    scaled_sum = scaled.sum(axis=0)
    for cols, xv in _views(X, block, check=False):
        comps[:, cols] = scaled.T @ xv - np.outer(scaled_sum, mean[cols])
    coef = evecs * sing
    if evals[0] * _EPS / evals[-1] > _ORTHO_LOSS_TOL:
        comps, coef = _reorthonormalise(comps, coef)
    return mean, coef, comps, sing, total_ss


def _centre_in_place(xb: FloatArray) -> FloatArray:
    """Subtract the column means of ``xb`` in place and return them. A second, correcting mean
    of the residual removes the O(N·eps) error of summing N rows one after another."""
    mu = xb.mean(axis=0)
    xb -= mu
    corr = xb.mean(axis=0)
    xb -= corr
    out: FloatArray = mu + corr
    return out


def _degenerate_eigenvalue(
    lam_max: float, raw_ss: float, n_frames: int, n_features: int
) -> float:
    """Eigenvalues of ``X_c X_cᵀ`` at or below this are rounding noise.

    Relative part: eigenvalues of the rounded Gram matrix are only known to ~eps·λ_max per
    dimension of the sum. Absolute part: centring in floating point leaves residuals of about
    N·eps·|x| even in constant columns, whose Gram is (N·eps)²·‖X‖² at most.
    """
    return max(max(n_frames, n_features) * _EPS * lam_max, (n_frames * _EPS) ** 2 * raw_ss)


def _reorthonormalise(comps: FloatArray, coef: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Cholesky QR of the rows of ``comps`` (V ← L⁻¹V, A ← A L so that A V is unchanged)."""
    chol = scipy.linalg.cholesky(comps @ comps.T, lower=True)
    comps = scipy.linalg.solve_triangular(chol, comps, lower=True)
    return comps, coef @ chol


def _fit_randomized(
    X: FloatArray, block: int, k: int, random_state: int | None, coefficients: bool = True
) -> _Fitted:
    """Randomized subspace iteration (Halko et al. 2011, Alg. 4.4), streamed by column blocks.

    Returns the same tuple as :func:`_fit_gram`.
    """
    n_frames, n_features = X.shape
    n_probe = min(k + _OVERSAMPLES, n_frames, n_features)
    n_iter = (
        _POWER_ITERATIONS_SMALL_K
        if k < 0.1 * min(n_frames, n_features)
        else _POWER_ITERATIONS_LARGE_K
    )
    rng = np.random.default_rng(random_state)
    omega = rng.standard_normal((n_features, n_probe))

    # Pass 1: mean, sums of squares and Y = X_c Ω.
    mean = np.empty(n_features)
    y = np.zeros((n_frames, n_probe))
    raw_ss = total_ss = 0.0
    for cols, xb in _blocks(X, block):
        raw_ss += float(np.vdot(xb, xb))
        mean[cols] = _centre_in_place(xb)
        total_ss += float(np.vdot(xb, xb))
        y += xb @ omega[cols]
    if k == 0 or total_ss <= 0.0:
        return mean, np.zeros((n_frames, 0)), np.zeros((0, n_features)), np.zeros(0), total_ss
    q = _orth(y)

    z = np.empty((n_features, n_probe))
    for _ in range(n_iter):
        q_sum = q.sum(axis=0)
        for cols, xv in _views(X, block, check=False):  # Z = X_cᵀ Q
            z[cols] = xv.T @ q - np.outer(mean[cols], q_sum)
        z = _normalise(z)
        y = np.zeros((n_frames, z.shape[1]))
        for cols, xv in _views(X, block, check=False):  # Y = X_c Z
            y += xv @ z[cols]
        y -= mean @ z
        q = _normalise(y)
    q = _orth(q)

    # B = Qᵀ X_c (l × D), whose small SVD gives the components.
    b = np.empty((q.shape[1], n_features))
    q_sum = q.sum(axis=0)
    for cols, xv in _views(X, block, check=False):
        b[:, cols] = q.T @ xv - np.outer(q_sum, mean[cols])
    u_b, sing, vt = scipy.linalg.svd(b, full_matrices=False, lapack_driver="gesdd")
    keep = sing**2 > _degenerate_eigenvalue(sing[0] ** 2, raw_ss, n_frames, n_features)
    keep[k:] = False
    comps = vt[keep]
    # Q Ũ Σ would skip a pass but is the projection onto span(Q), not onto the components:
    # project exactly so that fit_transform(X) equals fit(X).transform(X).
    coef = _project(X, block, mean, comps, check=False) if coefficients else None
    return mean, coef, comps, sing[keep], total_ss


def _centred32(X: FloatArray, block: int) -> tuple[FloatArray, FloatArray, float, float]:
    """The float32 solvers' first pass: ``mean (D,)`` float64, the centred ``X`` as float32
    ``(N, D)``, and the raw and centred sums of squares (float64).

    One float64 reduction for the mean, whose finiteness checks the values (a NaN or an
    infinity reaches its column's mean; only then is ``X`` searched for it, to name the
    frame), one BLAS dot for the sums of squares, one subtraction written as float32."""
    n_frames = X.shape[0]
    mean = np.asarray(X.mean(axis=0, dtype=np.float64))
    if not np.isfinite(mean).all():
        for j0, xb in _blocks(X, block):  # raises naming the frame (or the sum overflowed)
            del j0, xb
    x32 = np.empty(X.shape, dtype=np.float32)
    np.subtract(X, mean, out=x32, casting="same_kind")
    if X.dtype == np.float64:
        raw_ss = float(np.vdot(X, X))
    else:
        raw_ss = sum(float(np.vdot(xb, xb)) for _, xb in _blocks(X, block))
    # Σ (x - μ)² = Σ x² - N |μ|²: for offsets a few times their spread, a loss of a few eps
    total_ss = max(raw_ss - n_frames * float(mean @ mean), 0.0)
    return mean, x32, raw_ss, total_ss


def _resolved32(sing: FloatArray, k: int) -> bool:
    """Whether float32 resolves the ``k`` components (:data:`_FLOAT32_MIN_RATIO`)."""
    return len(sing) >= k > 0 and bool(sing[k - 1] > _FLOAT32_MIN_RATIO * sing[0] > 0)


def _fit_gram32(
    X: FloatArray, block: int, k: int, random_state: int | None, coefficients: bool
) -> _Fitted | None:
    """The Gram route in float32 (module docstring, ``"gram32"``); None hands over to the
    float64 one."""
    del random_state  # exact: no probes
    n_frames, n_features = X.shape
    if k == 0 or k >= n_frames:
        return None
    mean, x32, _, total_ss = _centred32(X, block)
    gram = (x32 @ x32.T).astype(np.float64)  # sgemm's syrk, half the flops of float64's
    evals, evecs = scipy.linalg.eigh(
        gram, subset_by_index=[n_frames - k, n_frames - 1], overwrite_a=True
    )
    sing = np.sqrt(np.maximum(evals[::-1], 0.0))
    if not _resolved32(sing, k):
        return None
    scaled = (evecs[:, ::-1] / sing).T.astype(np.float32)  # (k, N)
    # float32's rounding leaves the rows orthonormal to ~1e-6: made so in float64
    comps = _orthonormal_rows((scaled @ x32).astype(np.float64))
    del x32
    coef = _project(X, block, mean, comps, check=False) if coefficients else None
    return mean, coef, comps, sing, total_ss


def _fit_randomized32(
    X: FloatArray, block: int, k: int, random_state: int | None, coefficients: bool = True
) -> _Fitted | None:
    """The span found in float32, the components from a float64 eigenproblem (module
    docstring, ``"randomized32"``); None hands over to the float64 randomized solver."""
    n_frames, n_features = X.shape
    n_probe = min(k + _OVERSAMPLES_32, n_frames, n_features)
    if k == 0 or n_probe <= k:
        return None
    mean, x32, _, total_ss = _centred32(X, block)
    rng = np.random.default_rng(random_state)
    y = _sketch(x32, n_probe, rng)
    for _ in range(_POWER_ITERATIONS_32):
        y = x32 @ _orth(x32.T @ _orth(y))
    q = _orth(y)
    # Rayleigh-Ritz: B = Qᵀ X_c (l × D); its components from the eigenvectors of the small
    # B Bᵀ (float64; 10 ms where B's SVD took 210 on 2,000 × 30,000): the squared condition
    # is at most 1e6 here (_FLOAT32_MIN_RATIO), and the rows are re-orthonormalised after
    b = (q.T @ x32).astype(np.float64)
    del x32
    evals, evecs = scipy.linalg.eigh(b @ b.T, subset_by_index=[len(b) - k, len(b) - 1])
    sing = np.sqrt(np.maximum(evals[::-1], 0.0))
    if not _resolved32(sing, k):
        return None
    comps = _orthonormal_rows((evecs[:, ::-1] / sing).T @ b)
    coef = _project(X, block, mean, comps, check=False) if coefficients else None
    return mean, coef, comps, sing, total_ss


def _sketch(x32: FloatArray, n_probe: int, rng: np.random.Generator) -> FloatArray:
    """``X_c Ω`` for a random ``Ω`` (D × l) at about one addition per entry of ``X``.

    A sparse sign embedding (each column of ``X`` added with a random sign to one of ``p``
    buckets, Clarkson and Woodruff's CountSketch; Martinsson and Tropp 2020 §9.2), then a
    ``p × l`` Gaussian. The bucket of column ``j`` is ``j mod p`` with ``p`` the first prime
    from ``4 l``, so that any period of the column layout shorter than ``p`` (the three
    coordinates of a vertex, a grid's rings) is spread over every bucket; the buckets are then
    strided views of ``X``, summed without a copy. A Gaussian ``Ω`` costs ``l`` multiply-adds
    per entry (0.52 s against 0.03 s on 2,000 × 30,000, l = 110, for the same mean vertex
    error to 3e-5).
    """
    n_frames, n_features = x32.shape
    p = _prime_from(_SKETCH_BUCKETS_PER_PROBE * n_probe)
    signs = rng.choice(np.array([-1.0, 1.0], dtype=np.float32), size=n_features)
    m = n_features // p
    buckets = np.einsum("nmp,mp->np", x32[:, :m * p].reshape(n_frames, m, p),
                        signs[:m * p].reshape(m, p))
    rest = n_features - m * p
    if rest:
        buckets[:, :rest] += x32[:, m * p:] * signs[m * p:]
    out: FloatArray = buckets @ rng.standard_normal((p, n_probe), dtype=np.float32)
    return out


def _prime_from(n: int) -> int:
    """The first prime ``>= n``."""
    p = max(int(n), 2)
    while any(p % d == 0 for d in range(2, math.isqrt(p) + 1)):
        p += 1
    return p


def _orthonormal_rows(a: FloatArray) -> FloatArray:
    """Rows of ``a`` (k × D, nearly orthonormal) made orthonormal in float64: Cholesky QR,
    ``L⁻¹ a`` with the explicit inverse of the small, well-conditioned ``L`` (one product,
    5x faster than the triangular solve on 40 × 30,000), in C order as a loaded model's (BLAS
    sums in another order for another layout)."""
    chol = scipy.linalg.cholesky(a @ a.T, lower=True)
    out: FloatArray = np.ascontiguousarray(scipy.linalg.inv(chol) @ a)
    return out


def _normalise(a: FloatArray) -> FloatArray:
    """Well-conditioned basis of ``span(a)`` between power iterations: the L factor of a
    pivoted LU, cheaper than QR on a tall (D, l) matrix (as scikit-learn does; Halko et al.
    only need the span kept well conditioned, orthonormality is restored by the final QR)."""
    lower: FloatArray = scipy.linalg.lu(a, permute_l=True, check_finite=False)[0]
    return lower


def _orth(a: FloatArray) -> FloatArray:
    q, _ = scipy.linalg.qr(a, mode="economic", overwrite_a=True, check_finite=False)
    out: FloatArray = q
    return out


def _fix_signs(comps: FloatArray, coef: FloatArray | None
               ) -> tuple[FloatArray, FloatArray | None]:
    """Make the largest-magnitude entry of each component positive (deterministic output)."""
    if comps.shape[0] == 0:
        return comps, coef
    idx = np.argmax(np.abs(comps), axis=1)
    signs = np.sign(comps[np.arange(comps.shape[0]), idx])
    signs[signs == 0] = 1.0
    return comps * signs[:, None], None if coef is None else coef * signs


def _project(
    X: FloatArray, block: int, mean: FloatArray, comps: FloatArray, *, check: bool = True
) -> FloatArray:
    """``(X - mean) @ comps.T`` accumulated over column blocks."""
    out = np.zeros((X.shape[0], comps.shape[0]))
    for cols, xv in _views(X, block, check=check):
        out += xv @ comps[:, cols].T
    out -= mean @ comps.T
    return out


def _error_pass(
    X: FloatArray,
    block: int,
    mean: FloatArray,
    coef: FloatArray,
    comps: FloatArray,
    ks: Sequence[int],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean, RMS and max vertex error in mm of reconstructing ``X`` from the first ``k``
    coefficients, for each ``k`` in the sorted ``ks``; one streamed pass over ``X``.

    Within a column block the residual is updated incrementally from one ``k`` to the next.
    """
    ks = list(ks)
    n_frames, n_features = X.shape
    n_vertices = n_frames * (n_features // 3)
    sums = np.zeros(len(ks))
    sq_sums = np.zeros(len(ks))
    maxima = np.zeros(len(ks))
    for cols, xb in _blocks(X, block):
        xb -= mean[cols]
        done = 0
        for i, k in enumerate(ks):
            if k > done:
                xb -= coef[:, done:k] @ comps[done:k, cols]
                done = k
            per_vertex = xb.reshape(n_frames, -1, 3)
            sq = np.einsum("fvc,fvc->fv", per_vertex, per_vertex)
            sq_sums[i] += sq.sum()
            sums[i] += np.sqrt(sq).sum()
            maxima[i] = max(maxima[i], float(sq.max()))
    mean_mm = sums / n_vertices * _MM_PER_M
    rms_mm = np.sqrt(sq_sums / n_vertices) * _MM_PER_M
    max_mm = np.sqrt(maxima) * _MM_PER_M
    return mean_mm, rms_mm, max_mm


__all__ = ["OffsetPCA"]

