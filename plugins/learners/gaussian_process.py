"""Gaussian-process regression of the final cost with a wide RBF kernel (paper §3.2.3)."""

from __future__ import annotations

import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from harness import hookimpl
from harness.api import GoalTable
from harness_plugins.learners._common import CostRegressor, fit_scaler

TRUNCATE_QUANTILES = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]


class GaussianProcess(CostRegressor):
    """GP cost model ``U(g) ~ GP(0, σ² RBF(ℓ) + noise)`` on standardised features; choose the lowest mean.

    The paper found "a wide Gaussian radial basis kernel performed the best, since we need far
    knowledge transfers": the isotropic length scale ℓ (in training standard deviations) starts at
    ``length_scale`` and the marginal-likelihood fit may only move it within ``length_scale_bounds``,
    whose lower end keeps the kernel wide. Targets are normalised (``normalize_y``).

    Parameters
    ----------
    variant : {"vanilla", "data_efficient"}
        ``data_efficient`` clips the training costs at ``truncate_quantile`` (§3.2.3b).
    truncate_quantile : float in (0, 1] or None
        Data-efficient variant only; ``None`` uses 0.7.
    length_scale : float
        Initial RBF length scale.
    length_scale_bounds : (float, float)
        Range the length scale is optimised in.
    max_samples : int
        Exact GP cost is cubic in the rows: above this many training rows a seeded subsample is used.
    random_state : int
        Seed of the subsample.

    Attributes
    ----------
    gp_ : fitted ``sklearn.gaussian_process.GaussianProcessRegressor``
    scaler_ : feature standardiser
    threshold_ : float
    n_samples_fit_ : int
    """

    def __init__(
        self,
        variant: str = "vanilla",
        truncate_quantile: float | None = None,
        length_scale: float = 5.0,
        length_scale_bounds: tuple[float, float] = (2.0, 100.0),
        max_samples: int = 1500,
        random_state: int = 0,
    ):
        self.variant = variant
        self.truncate_quantile = truncate_quantile
        self.length_scale = length_scale
        self.length_scale_bounds = length_scale_bounds
        self.max_samples = max_samples
        self.random_state = random_state

    @classmethod
    def hyperparameter_grid(cls, variant):
        return {"truncate_quantile": list(TRUNCATE_QUANTILES)} if variant == "data_efficient" else {}

    def fit(self, table: GoalTable) -> "GaussianProcess":
        X, y = self._targets(table)
        if len(X) > self.max_samples:
            rng = np.random.default_rng(self.random_state)
            pick = np.sort(rng.choice(len(X), size=self.max_samples, replace=False))
            X, y = X[pick], y[pick]
        self.n_samples_fit_ = len(X)
        self.scaler_ = fit_scaler(X)
        kernel = ConstantKernel(1.0, (1e-2, 1e2)) * RBF(
            length_scale=self.length_scale, length_scale_bounds=tuple(self.length_scale_bounds)
        ) + WhiteKernel(noise_level=0.1, noise_level_bounds=(1e-6, 1e1))
        self.gp_ = GaussianProcessRegressor(
            kernel=kernel, normalize_y=True, n_restarts_optimizer=0, random_state=self.random_state
        ).fit(self.scaler_.transform(X), y)
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        X = self._features(table)
        return self.gp_.predict(self.scaler_.transform(X))


@hookimpl
def harness_register_learners(register):
    register("gaussian_process", GaussianProcess)
