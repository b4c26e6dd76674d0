"""Linear regression of the final cost (paper §3.2.3): w = F†C, choose the argmin of the prediction."""

from __future__ import annotations

import numpy as np
from harness_plugins.learners._common import CostRegressor

from harness import hookimpl
from harness.api import GoalTable

TRUNCATE_QUANTILES = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]


class LinearRegression(CostRegressor):
    """Least-squares cost model ``U(g) ≈ wᵀ[f_g, 1]`` (paper §3.2.3a, w = F†C).

    Parameters
    ----------
    variant : {"vanilla", "data_efficient"}
        ``vanilla`` fits the raw costs; ``data_efficient`` clips them at ``truncate_quantile``
        of the training costs first (§3.2.3b).
    truncate_quantile : float in (0, 1] or None
        Data-efficient variant only; ``None`` uses 0.7.

    Validation search (the core's, harness/evaluation.py): the data-efficient variant searches
    ``truncate_quantile`` over :data:`TRUNCATE_QUANTILES` by the fit error on the low- and
    medium-cost validation examples (``low_cost_fit_error``, paper Fig. 6 right); the vanilla
    variant has nothing to search.
    random_state : int
        Unused (the fit is deterministic); kept for a uniform learner signature.

    Attributes
    ----------
    coef_ : (d,) array
        Weights of the feature columns.
    intercept_ : float
    threshold_ : float
        Cost the training targets were clipped at (inf for vanilla).
    """

    def __init__(self, variant: str = "vanilla", truncate_quantile: float | None = None, random_state: int = 0):
        self.variant = variant
        self.truncate_quantile = truncate_quantile
        self.random_state = random_state

    @classmethod
    def hyperparameter_grid(cls, variant):
        return {"truncate_quantile": list(TRUNCATE_QUANTILES)} if variant == "data_efficient" else {}

    def fit(self, table: GoalTable) -> LinearRegression:
        X, y = self._targets(table)
        F = np.column_stack([X, np.ones(len(X))])
        # lstsq returns the minimum-norm solution, i.e. pinv(F) @ C, without forming the pseudo-inverse.
        w, *_ = np.linalg.lstsq(F, y, rcond=None)
        self.coef_ = w[:-1]
        self.intercept_ = float(w[-1])
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        return self._features(table) @ self.coef_ + self.intercept_


@hookimpl
def harness_register_learners(register):
    register("linear_regression", LinearRegression)
