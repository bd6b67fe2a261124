"""Regression from semantic parameters γ to PCA coefficients (paper §3.3).

A fully connected network with two hidden layers (60 and 80 units, tanh as in OpenNN, which
the paper used), mean-squared error, quasi-Newton optimisation (L-BFGS with a strong-Wolfe line
search), 20 % of the training frames held out for validation and training stopped when the
validation error starts to rise (the best weights are kept).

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
from clothlayer.typed import FloatArray, IntArray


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
            return self._fit(X, Y, progress, should_stop)

    def _fit(
        self,
        X: FloatArray,
        Y: FloatArray,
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
        order = rng.permutation(n)
        n_val = int(round(self.validation_fraction * n))
        n_val = min(max(n_val, 1 if self.validation_fraction > 0 else 0), n - 1)
        val_idx: IntArray = np.sort(order[:n_val])
        train_idx: IntArray = np.sort(order[n_val:])
        self.validation_indices_ = val_idx

        x_train, y_train = xs[train_idx], ys[train_idx]
        noise_cols = np.asarray(list(self.noise_columns), dtype=np.int64)
        if noise_cols.size and self.noise_copies > 0:
            copies = [x_train]
            for _ in range(self.noise_copies):
                noisy = x_train.copy()
                noisy[:, noise_cols] += rng.normal(scale=self.noise_std,
                                                   size=(len(x_train), noise_cols.size))
                copies.append(noisy)
            x_train = np.concatenate(copies)
            y_train = np.tile(y_train, (self.noise_copies + 1, 1))

        net = _build_network(X.shape[1], self.hidden_units, Y.shape[1])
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
            if n_val == 0:
                with torch.no_grad():
                    return float(torch.mean((net(xt) - yt) ** 2))
            with torch.no_grad():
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
        self.network_ = net
        self.n_iterations_ = iterations
        self.validation_history_ = np.asarray(history)
        self.validation_loss_ = best
        return self

    def _check(self) -> None:
        if not hasattr(self, "network_"):
            raise NotFittedError("this ClothingRegressor is not fitted yet; call fit first")

    def predict(self, X: FloatArray) -> FloatArray:
        """Predict PCA coefficients.

        Parameters
        ----------
        X : (N, P) float

        Returns
        -------
        (N, K) float64
        """
        import torch

        self._check()
        xs = (np.asarray(X, dtype=np.float64) - self.x_mean_) / self.x_scale_
        with torch.no_grad(), _single_thread():
            ys = self.network_(torch.from_numpy(xs)).numpy()
        return np.asarray(ys * self.y_scale_ + self.y_mean_)

    def to_arrays(self) -> dict[str, FloatArray]:
        """The fitted state as plain arrays (for NPZ persistence, never pickle)."""
        self._check()
        out: dict[str, FloatArray] = {
            "reg_x_mean": self.x_mean_, "reg_x_scale": self.x_scale_,
            "reg_y_mean": self.y_mean_, "reg_y_scale": np.asarray(self.y_scale_),
            "reg_hidden": np.asarray(self.hidden_units, dtype=np.int64),
        }
        for i, (key, value) in enumerate(self.network_.state_dict().items()):
            out[f"reg_param_{i:02d}_{key.replace('.', '_')}"] = value.numpy().copy()
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, FloatArray]) -> ClothingRegressor:
        """Rebuild a fitted regressor from :meth:`to_arrays` output."""
        import torch

        hidden = tuple(int(h) for h in arrays["reg_hidden"])
        reg = cls(hidden_units=hidden)
        reg.x_mean_ = np.asarray(arrays["reg_x_mean"])
        reg.x_scale_ = np.asarray(arrays["reg_x_scale"])
        reg.y_mean_ = np.asarray(arrays["reg_y_mean"])
        reg.y_scale_ = float(arrays["reg_y_scale"])
        net = _build_network(len(reg.x_mean_), hidden, len(reg.y_mean_))
        keys = sorted(k for k in arrays if k.startswith("reg_param_"))
        state = dict(zip(net.state_dict().keys(),
                         (torch.from_numpy(np.asarray(arrays[k])) for k in keys), strict=True))
        net.load_state_dict(state)
        reg.network_ = net
        return reg
