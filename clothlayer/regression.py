"""Regression from semantic parameters γ to PCA coefficients (paper §3.3).

A fully connected network with two hidden layers (60 and 80 units, tanh as in OpenNN, which
the paper used), mean-squared error, quasi-Newton optimisation (L-BFGS with a strong-Wolfe line
search), training stopped when the error on held-out validation frames starts to rise (the
best weights are kept).

With several sequences (at least :data:`MIN_VALIDATION_GROUPS`) the validation frames are whole
sequences, not random frames: a random frame's neighbours, a
thirtieth of a second away, are in the training set, so random-frame validation measures
interpolation in time and never stops the network from learning each clip by heart. On
``bench/generalization_report.py`` (leave one mocap clip out) the network so trained predicted
every held-out clip's PCA coefficients worse than their training mean (R² -0.2 to -9 over 13
clips), while the PCA subspace bounds the error at 11-34 mm against the quasi-static layer's
48-83 mm: the loss was the regression's, not the subspace's.

Hence (:func:`validation_folds`): the sequences (single frames of a single capture) are dealt
into ``1 / validation_fraction`` folds; one network per fold is trained on the others and
stopped on it; the prediction is the mean of the fold networks, shrunk per PCA component
toward the training mean (the quasi-static layer): ``y_mean + λ_k (mean_net(x) − y_mean)``,
with ``λ_k ∈ [0, 1]`` the least-squares factor on the out-of-fold predictions, i.e. on motion
each network never saw. A component the network predicts on unseen motion keeps its
prediction; one it only memorised falls back to the prior. The out-of-fold Mahalanobis
distances give :meth:`ClothingRegressor.support` its reference (used by
:mod:`clothlayer.synthesis.bounds`).

Inputs are standardised per column. Outputs are centred and divided by one common scale, not
per column: the PCA components are orthonormal, so the loss then stays proportional to the
squared offset error, whereas per-column z-scores would weight the noisiest last component as
much as the first.

Per-sequence parameters (materials, fits) are few distinct points; to keep the network from
memorising them, training rows are replicated with Gaussian noise on those columns (§5.2, §5.3).
The noise is drawn once, so the L-BFGS objective stays deterministic.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from clothlayer.constants import HIDDEN_UNITS, VALIDATION_FRACTION
from clothlayer.errors import NotFittedError, ValidationError
from clothlayer.typed import BoolArray, FloatArray, IntArray

#: With at least this many sequences, validation holds out whole sequences; with fewer (one
#: capture, the paper's setting, whose held-out frames are random frames of the same motion),
#: random frames. Holding out contiguous blocks of a single capture asks the network to
#: predict a motion segment it never saw from the one remaining: on bench/crane_report.py it
#: shrank every component toward the mean and E_pred went 4.60 -> 14.5 mm. 3: with two
#: sequences, one held out leaves a single one to train on.
MIN_VALIDATION_GROUPS = 3
#: Ridge added to the correlation matrix of the standardised training inputs before it is
#: inverted for the Mahalanobis distance (:meth:`ClothingRegressor.support`): about 100 input
#: columns over a few hundred correlated frames make the matrix near-singular, and an
#: unregularised inverse calls a held-out walk as far from the training walks as a dance.
DISTANCE_RIDGE = 0.1
#: Percentile of the out-of-fold frames' distances (unseen motion on which the shrinkage was
#: fitted) up to which the network is trusted as fitted. The upper tail of those distances is
#: the training set's own most unusual clips, the very frames the shrinkage fitted worst; on
#: bench/generalization_report.py the 50th/75th/90th percentiles gave a held-out dance
#: 70.5/71.9/77.6 mm (quasi-static 69.6) and cost at most 4.3/1.1/0 mm on the in-range clips.
DISTANCE_PERCENTILE = 75.0


@contextlib.contextmanager
def _single_thread() -> Iterator[None]:
    """Run torch on one thread: this network is tiny, and the two-loop recursion of L-BFGS
    makes ~100 vector dot products per iteration, each of which costs 10x more when torch
    hands it to a thread pool on a loaded 2-core machine (measured: 31 us vs 2 us)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _build_network(n_in: int, hidden: Sequence[int], n_out: int) -> Any:
    import torch

    layers: list[Any] = []
    width = n_in
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.Tanh()]
        width = h
    layers.append(torch.nn.Linear(width, n_out))
    return torch.nn.Sequential(*layers).to(torch.float64)


class ClothingRegressor:
    """MLP regressor γ -> PCA coefficients, scikit-learn style.

    Parameters
    ----------
    hidden_units : tuple of int
        Hidden layer sizes (paper: 60, 80).
    validation_fraction : float
        Fraction of the training frames used only to decide when to stop.
    max_iterations : int
        Upper bound on L-BFGS iterations.
    patience : int
        Validation checks (each after ``check_every`` iterations) without improvement before
        stopping.
    check_every : int
        L-BFGS iterations between validation checks.
    noise_columns : sequence of int
        Input columns (per-sequence parameters) that get Gaussian noise.
    noise_std : float
        Standard deviation of that noise, in units of each column's standard deviation.
    noise_copies : int
        Noisy replicas of every training row (0 disables the augmentation).
    random_state : int
        Seeds the split, the noise and the initial weights.
    """

    #: Inverse second-moment matrix of the standardised training inputs (None: a model saved
    #: before the distance existed).
    inverse_covariance_: FloatArray | None

    def __init__(
        self,
        hidden_units: tuple[int, ...] = HIDDEN_UNITS,
        *,
        validation_fraction: float = VALIDATION_FRACTION,
        max_iterations: int = 1500,
        patience: int = 8,
        check_every: int = 10,
        noise_columns: Sequence[int] = (),
        noise_std: float = 0.1,
        noise_copies: int = 4,
        random_state: int = 0,
    ) -> None:
        self.hidden_units = hidden_units
        self.validation_fraction = validation_fraction
        self.max_iterations = max_iterations
        self.patience = patience
        self.check_every = check_every
        self.noise_columns = noise_columns
        self.noise_std = noise_std
        self.noise_copies = noise_copies
        self.random_state = random_state

    def fit(
        self,
        X: FloatArray,
        Y: FloatArray,
        *,
        groups: IntArray | None = None,
        progress: Callable[[float], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> ClothingRegressor:
        """Fit the network.

        Parameters
        ----------
        X : (N, P) float
            Semantic parameters per frame.
        Y : (N, K) float
            PCA coefficients per frame.
        groups : (N,) int, optional
            The sequence of every row, rows of a sequence in time order (default: one
            sequence). Validation holds out whole sequences, or single frames of fewer than
            :data:`MIN_VALIDATION_GROUPS` sequences (:func:`validation_folds`).
        progress : callable, optional
            Called with the fraction of ``max_iterations`` done.
        should_stop : callable, optional
            Polled between checks; returning True stops early (the caller decides what that
            means, e.g. cancellation).

        Returns
        -------
        self
        """
        with _single_thread():
            return self._fit(X, Y, groups, progress, should_stop)

    def _fit(
        self,
        X: FloatArray,
        Y: FloatArray,
        groups: IntArray | None,
        progress: Callable[[float], None] | None,
        should_stop: Callable[[], bool] | None,
    ) -> ClothingRegressor:
        import torch

        X = np.asarray(X, dtype=np.float64)
        Y = np.asarray(Y, dtype=np.float64)
        if X.ndim != 2 or Y.ndim != 2 or len(X) != len(Y):
            raise ValidationError("X (N, P) and Y (N, K) must have the same number of rows",
                                  field="X", value=(X.shape, Y.shape))
        if len(X) < 2:
            raise ValidationError("regression needs at least 2 frames", field="frames",
                                  value=len(X))
        if not (np.isfinite(X).all() and np.isfinite(Y).all()):
            raise ValidationError("regression inputs must be finite", field="X")
        rng = np.random.default_rng(self.random_state)
        torch.manual_seed(self.random_state)

        self.x_mean_ = X.mean(axis=0)
        x_std = X.std(axis=0)
        self.x_scale_ = np.where(x_std > 1e-12, x_std, 1.0)
        self.y_mean_ = Y.mean(axis=0)
        y_scale = float(np.sqrt(((Y - self.y_mean_) ** 2).sum(axis=1).mean()))
        self.y_scale_ = y_scale if y_scale > 1e-12 else 1.0

        xs = (X - self.x_mean_) / self.x_scale_
        ys = (Y - self.y_mean_) / self.y_scale_
        n = len(xs)
        group = (np.zeros(n, dtype=np.int64) if groups is None
                 else np.asarray(groups, dtype=np.int64).reshape(-1))
        if len(group) != n:
            raise ValidationError("groups must have one entry per row", field="groups",
                                  value=len(group))
        folds = validation_folds(group, self.validation_fraction, rng)
        noise_cols = np.asarray(list(self.noise_columns), dtype=np.int64)
        networks: list[Any] = []
        out_of_fold = np.zeros_like(ys)
        distance = np.zeros(n)
        losses: list[float] = []
        self.n_iterations_ = 0
        for number, val_mask in enumerate(folds):
            def fold_progress(fraction: float, number: int = number) -> None:
                if progress is not None:
                    progress((number + fraction) / len(folds))

            val_idx: IntArray = np.flatnonzero(val_mask)
            train_idx: IntArray = np.flatnonzero(~val_mask)
            net, iterations, history, best = self._fit_network(
                xs, ys, train_idx, val_idx, noise_cols, rng, fold_progress, should_stop)
            networks.append(net)
            losses.append(best)
            self.n_iterations_ += iterations
            self.validation_history_ = history
            if len(val_idx):
                with torch.no_grad():
                    out_of_fold[val_idx] = net(torch.from_numpy(xs[val_idx])).numpy()
                rows = xs[train_idx]
                distance[val_idx] = _mahalanobis(xs[val_idx], _inverse_correlation(rows))
            if should_stop is not None and should_stop():
                break
        self.networks_ = networks
        self.validation_loss_ = float(np.mean(losses))
        self.inverse_covariance_ = _inverse_correlation(xs)
        held = np.zeros(n, dtype=bool)
        for mask in folds[:len(networks)]:
            held |= mask
        self.shrinkage_ = np.ones(Y.shape[1])
        if held.any():
            p, y = out_of_fold[held], ys[held]
            # least squares of y ≈ λ p per component on frames no network saw, λ in [0, 1]:
            # 0 keeps the training mean
            num, den = (p * y).sum(axis=0), (p * p).sum(axis=0)
            self.shrinkage_ = np.clip(np.where(den > 1e-12, num / np.maximum(den, 1e-12), 0.0),
                                      0.0, 1.0)
            #: the out-of-fold distances (kept on the fitted object, not saved)
            self.validation_distances_ = distance[held]
            self.distance_reference_ = float(np.percentile(distance[held],
                                                           DISTANCE_PERCENTILE))
        else:
            self.distance_reference_ = float(np.percentile(
                _mahalanobis(xs, self.inverse_covariance_), DISTANCE_PERCENTILE))
        return self

    def _fit_network(
        self,
        xs: FloatArray,
        ys: FloatArray,
        train_idx: IntArray,
        val_idx: IntArray,
        noise_cols: IntArray,
        rng: np.random.Generator,
        progress: Callable[[float], None] | None,
        should_stop: Callable[[], bool] | None,
    ) -> tuple[Any, int, FloatArray, float]:
        """One network on ``train_idx``, stopped on ``val_idx`` (on the training rows when
        empty); returns it with its iterations, validation history and best loss."""
        import torch

        n_val = len(val_idx)
        x_train, y_train = xs[train_idx], ys[train_idx]
        if noise_cols.size and self.noise_copies > 0:
            copies = [x_train]
            for _ in range(self.noise_copies):
                noisy = x_train.copy()
                noisy[:, noise_cols] += rng.normal(scale=self.noise_std,
                                                   size=(len(x_train), noise_cols.size))
                copies.append(noisy)
            x_train = np.concatenate(copies)
            y_train = np.tile(y_train, (self.noise_copies + 1, 1))

        net = _build_network(xs.shape[1], self.hidden_units, ys.shape[1])
        xt, yt = torch.from_numpy(x_train), torch.from_numpy(y_train)
        xv, yv = torch.from_numpy(xs[val_idx]), torch.from_numpy(ys[val_idx])
        optimiser = torch.optim.LBFGS(net.parameters(), lr=1.0, max_iter=self.check_every,
                                      history_size=50, line_search_fn="strong_wolfe",
                                      tolerance_grad=1e-10, tolerance_change=1e-14)

        def closure() -> Any:
            optimiser.zero_grad()
            loss = torch.mean((net(xt) - yt) ** 2)
            loss.backward()
            return loss

        def val_loss() -> float:
            with torch.no_grad():
                if n_val == 0:
                    return float(torch.mean((net(xt) - yt) ** 2))
                return float(torch.mean((net(xv) - yv) ** 2))

        best = val_loss()
        best_state = {k: v.clone() for k, v in net.state_dict().items()}
        history = [best]
        bad_checks = 0
        iterations = 0
        while iterations < self.max_iterations:
            optimiser.step(closure)
            iterations += self.check_every
            current = val_loss()
            history.append(current)
            if current < best - 1e-12 * max(1.0, abs(best)):
                best, bad_checks = current, 0
                best_state = {k: v.clone() for k, v in net.state_dict().items()}
            else:
                bad_checks += 1
            if progress is not None:
                progress(min(1.0, iterations / self.max_iterations))
            if bad_checks >= self.patience or (should_stop is not None and should_stop()):
                break
        net.load_state_dict(best_state)
        return net, iterations, np.asarray(history), best

    def _check(self) -> None:
        if not hasattr(self, "networks_"):
            raise NotFittedError("this ClothingRegressor is not fitted yet; call fit first")

    def predict(self, X: FloatArray) -> FloatArray:
        """Predict PCA coefficients: the mean of the fold networks, shrunk per component
        toward the training mean.

        Parameters
        ----------
        X : (N, P) float

        Returns
        -------
        (N, K) float64
        """
        import torch

        self._check()
        xs = torch.from_numpy((np.asarray(X, dtype=np.float64) - self.x_mean_) / self.x_scale_)
        with torch.no_grad(), _single_thread():
            ys = np.mean([net(xs).numpy() for net in self.networks_], axis=0)
        return np.asarray(ys * (self.shrinkage_ * self.y_scale_) + self.y_mean_)

    def support(self, X: FloatArray) -> FloatArray:
        """How far the training data supports the network at each row, in ``[0, 1]``.

        1 up to the reference distance (the :data:`DISTANCE_PERCENTILE` of the held-out folds'
        Mahalanobis distances from the inputs their network was trained on); beyond,
        ``(reference / distance)²``: a frame twice as far from the training motion as unseen
        validation motion keeps a quarter of the network's departure from the training mean.
        Models saved without the distance return 1.

        Parameters
        ----------
        X : (N, P) float

        Returns
        -------
        (N,) float64
        """
        self._check()
        X = np.asarray(X, dtype=np.float64)
        if self.inverse_covariance_ is None:
            return np.ones(len(X))
        d = _mahalanobis((X - self.x_mean_) / self.x_scale_, self.inverse_covariance_)
        # squared: far from its data an MLP's departure from the mean grows about linearly
        # with the distance, so (ref/d)² makes the kept departure fall as 1/d, not level off
        return np.asarray(np.minimum(1.0, self.distance_reference_ / np.maximum(d, 1e-12)) ** 2)

    def to_arrays(self) -> dict[str, FloatArray]:
        """The fitted state as plain arrays (for NPZ persistence, never pickle)."""
        self._check()
        out: dict[str, FloatArray] = {
            "reg_x_mean": self.x_mean_, "reg_x_scale": self.x_scale_,
            "reg_y_mean": self.y_mean_, "reg_y_scale": np.asarray(self.y_scale_),
            "reg_hidden": np.asarray(self.hidden_units, dtype=np.int64),
            "reg_shrinkage": self.shrinkage_,
            "reg_n_networks": np.asarray(len(self.networks_)),
        }
        if self.inverse_covariance_ is not None:
            out["reg_inverse_covariance"] = self.inverse_covariance_
            out["reg_distance_reference"] = np.asarray(self.distance_reference_)
        for n, net in enumerate(self.networks_):
            prefix = "reg_param_" if n == 0 else f"reg_net{n:02d}_param_"
            for i, (key, value) in enumerate(net.state_dict().items()):
                out[f"{prefix}{i:02d}_{key.replace('.', '_')}"] = value.numpy().copy()
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, FloatArray]) -> ClothingRegressor:
        """Rebuild a fitted regressor from :meth:`to_arrays` output (also one saved before
        the fold networks, the shrinkage and the distance existed: one network, no
        shrinkage, support 1)."""
        import torch

        hidden = tuple(int(h) for h in arrays["reg_hidden"])
        reg = cls(hidden_units=hidden)
        reg.x_mean_ = np.asarray(arrays["reg_x_mean"])
        reg.x_scale_ = np.asarray(arrays["reg_x_scale"])
        reg.y_mean_ = np.asarray(arrays["reg_y_mean"])
        reg.y_scale_ = float(arrays["reg_y_scale"])
        reg.shrinkage_ = np.asarray(arrays.get("reg_shrinkage", np.ones(len(reg.y_mean_))))
        reg.inverse_covariance_ = (np.asarray(arrays["reg_inverse_covariance"])
                                   if "reg_inverse_covariance" in arrays else None)
        reg.distance_reference_ = float(arrays.get("reg_distance_reference", np.inf))
        networks = []
        for n in range(int(arrays.get("reg_n_networks", 1))):
            prefix = "reg_param_" if n == 0 else f"reg_net{n:02d}_param_"
            net = _build_network(len(reg.x_mean_), hidden, len(reg.y_mean_))
            keys = sorted(k for k in arrays if k.startswith(prefix))
            state = dict(zip(net.state_dict().keys(),
                             (torch.from_numpy(np.asarray(arrays[k])) for k in keys),
                             strict=True))
            net.load_state_dict(state)
            networks.append(net)
        reg.networks_ = networks
        return reg


def _inverse_correlation(xs: FloatArray) -> FloatArray:
    """Inverse of the (ridge-regularised) second-moment matrix of standardised rows."""
    corr = xs.T @ xs / max(len(xs), 1)
    return np.asarray(np.linalg.inv(corr + DISTANCE_RIDGE * np.eye(len(corr))))


def _mahalanobis(xs: FloatArray, inverse: FloatArray) -> FloatArray:
    """Mahalanobis distance of standardised rows from the origin (the training mean)."""
    return np.asarray(np.sqrt(np.maximum(np.einsum("ti,ij,tj->t", xs, inverse, xs), 0.0)))


def validation_folds(groups: IntArray, fraction: float, rng: np.random.Generator
                     ) -> list[BoolArray]:
    """Validation folds: masks of held-out rows, whole sequences (or frames of too few).

    With at least :data:`MIN_VALIDATION_GROUPS` sequences the units are whole sequences; with
    fewer, single frames. The units, in random order, are dealt into ``round(1 / fraction)``
    folds (at most one per unit), so every row is held out by exactly one fold and each fold
    holds out about ``fraction`` of the rows. ``fraction`` 0 (or fewer than 2 rows): one fold
    holding out nothing.

    Parameters
    ----------
    groups : (N,) int
    fraction : float
    rng : numpy Generator

    Returns
    -------
    list of (N,) bool
    """
    n = len(groups)
    if fraction <= 0 or n < 2:
        return [np.zeros(n, dtype=bool)]
    labels = np.unique(groups)
    units = (np.searchsorted(labels, groups) if len(labels) >= MIN_VALIDATION_GROUPS
             else np.arange(n))
    sizes = np.bincount(units)
    n_folds = int(min(max(2, round(1.0 / fraction)), len(sizes)))
    # deal the units in random order, largest first, each to the fold with the fewest rows
    order = rng.permutation(len(sizes))
    order = order[np.argsort(-sizes[order], kind="stable")]
    fold_of = np.zeros(len(sizes), dtype=np.int64)
    rows_in = np.zeros(n_folds)
    for u in order:
        f = int(rows_in.argmin())
        fold_of[u] = f
        rows_in[f] += sizes[u]
    assignment = fold_of[units]
    return [assignment == f for f in range(n_folds)]
