"""Gaussian-process regression of the final cost with a wide RBF kernel (paper §3.2.3)."""

from __future__ import annotations

import warnings

import numpy as np
from harness_plugins.learners._common import CostRegressor, fit_scaler, standardise
from threadpoolctl import ThreadpoolController

from harness import hookimpl
from harness.api import GoalTable

TRUNCATE_QUANTILES = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
# L-BFGS-B iterations of the marginal-likelihood fit: bounds the worst case (a flat likelihood
# surface, e.g. with outliers) without changing well-posed fits, which converge in far fewer.
MAX_KERNEL_ITER = 50


_BLAS_CONTROLLER: ThreadpoolController | None = None


def _one_blas_thread():
    """``threadpool_limits(limits=1, user_api="blas")`` without rescanning the loaded libraries.

    ``threadpool_limits`` inspects every loaded shared library on each call (~3 ms), and
    :meth:`GaussianProcess.score` runs once per situation. The controller is built at the first
    call, after importing what a GP computes with (scipy and scikit-learn, imported here rather than
    with this module so that `harness validate` does not pay for them): numpy's and scipy's BLAS are
    loaded then, so the thread limit, and hence the numbers, are the same as before.
    """
    global _BLAS_CONTROLLER
    if _BLAS_CONTROLLER is None:
        import scipy.optimize  # noqa: F401 - loads scipy's BLAS before the controller lists libraries
        import sklearn.gaussian_process  # noqa: F401

        _BLAS_CONTROLLER = ThreadpoolController()
    return _BLAS_CONTROLLER.limit(limits=1, user_api="blas")


def _bounded_lbfgs(obj_func, initial_theta, bounds):
    """sklearn's default kernel optimizer with an iteration cap."""
    import scipy.optimize

    result = scipy.optimize.minimize(
        obj_func, initial_theta, method="L-BFGS-B", jac=True, bounds=bounds, options={"maxiter": MAX_KERNEL_ITER}
    )
    return result.x, result.fun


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

    Validation search (the core's, harness/evaluation.py): the data-efficient variant searches
    ``truncate_quantile`` over :data:`TRUNCATE_QUANTILES` by the fit error on the low- and
    medium-cost validation examples (``low_cost_fit_error``, paper Fig. 6 right); the kernel is fitted
    by marginal likelihood, so the vanilla variant has nothing to search.
    length_scale : float
        Initial RBF length scale.
    length_scale_bounds : (float, float)
        Range the length scale is optimised in.
    max_samples : int
        Exact GP cost is cubic in the rows: above this many training rows a seeded subsample is used.
    hyper_samples : int
        Rows (a seeded subsample) the kernel parameters are fitted on by maximising the marginal
        likelihood; the GP is then conditioned on all ``max_samples`` rows with that kernel.
    random_state : int
        Seed of the subsample.

    Attributes
    ----------
    gp_ : fitted ``sklearn.gaussian_process.GaussianProcessRegressor``
    kernel_ : the fitted kernel (amplitude, length scale, noise level)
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
        hyper_samples: int = 500,
        random_state: int = 0,
    ):
        self.variant = variant
        self.truncate_quantile = truncate_quantile
        self.length_scale = length_scale
        self.length_scale_bounds = length_scale_bounds
        self.max_samples = max_samples
        self.hyper_samples = hyper_samples
        self.random_state = random_state

    @classmethod
    def hyperparameter_grid(cls, variant):
        return {"truncate_quantile": list(TRUNCATE_QUANTILES)} if variant == "data_efficient" else {}

    def fit(self, table: GoalTable) -> GaussianProcess:
        # Cholesky factors of a few hundred rows are several times faster on one BLAS thread than on
        # threads competing with the harness's own worker processes.
        with _one_blas_thread():
            return self._fit(table)

    def _fit(self, table: GoalTable) -> GaussianProcess:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        X, y = self._targets(table)
        rng = np.random.default_rng(self.random_state)
        if len(X) > self.max_samples:
            pick = np.sort(rng.choice(len(X), size=self.max_samples, replace=False))
            X, y = X[pick], y[pick]
        self.n_samples_fit_ = len(X)
        self.scaler_ = fit_scaler(X)
        Z = standardise(self.scaler_, X)
        kernel = ConstantKernel(1.0, (1e-2, 1e4)) * RBF(
            length_scale=self.length_scale, length_scale_bounds=tuple(self.length_scale_bounds)
        ) + WhiteKernel(noise_level=0.1, noise_level_bounds=(1e-6, 1e1))
        # Marginal-likelihood steps cost O(n³) each: fit the three kernel parameters on a seeded
        # subsample, then condition the GP on all rows with the kernel fixed.
        hyper = np.arange(len(Z))
        if len(Z) > self.hyper_samples:
            hyper = np.sort(rng.choice(len(Z), size=self.hyper_samples, replace=False))
        with warnings.catch_warnings():
            # Reaching the length-scale bound is by design (the kernel is kept wide), not a failure.
            warnings.simplefilter("ignore", ConvergenceWarning)
            tuned = GaussianProcessRegressor(
                kernel=kernel, normalize_y=True, optimizer=_bounded_lbfgs, n_restarts_optimizer=0,
                random_state=self.random_state,
            ).fit(Z[hyper], y[hyper])
        self.kernel_ = tuned.kernel_
        self.gp_ = GaussianProcessRegressor(
            kernel=tuned.kernel_, normalize_y=True, optimizer=None, random_state=self.random_state
        ).fit(Z, y)
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        X = self._features(table)
        with _one_blas_thread():
            return self.gp_.predict(standardise(self.scaler_, X))


@hookimpl
def harness_register_learners(register):
    register("gaussian_process", GaussianProcess)
