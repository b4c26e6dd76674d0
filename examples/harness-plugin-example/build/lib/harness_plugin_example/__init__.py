"""An example third-party plugin: a k-nearest-neighbour cost regressor and a joint-limit feature.

Install it next to goalset-harness (``pip install -e examples/harness-plugin-example``) and
``harness list`` shows ``knn_regression`` among the learners and ``joint_limit_margin`` among the
features; a suite can then name them like any built-in.
"""

from __future__ import annotations

import numpy as np
from sklearn.neighbors import KNeighborsRegressor

from harness import hookimpl
from harness.api import Feature, FeatureContext, GoalTable, Learner


class KnnCostRegressor(Learner):
    """Argmin-regression with a k-nearest-neighbour regressor of the final cost.

    Data-efficient variant: costs are truncated at the ``truncate_quantile`` quantile of the
    training costs, as the paper does for its regressors (§3.2.3b).
    """

    predicts_cost = True

    def __init__(self, variant="vanilla", n_neighbors=5, truncate_quantile=1.0):
        self.variant = variant
        self.n_neighbors = n_neighbors
        self.truncate_quantile = truncate_quantile

    @classmethod
    def hyperparameter_grid(cls, variant):
        grid = {"n_neighbors": [3, 5, 9]}
        if variant == "data_efficient":
            grid["truncate_quantile"] = [0.5, 0.75, 1.0]
        return grid

    def fit(self, table: GoalTable) -> "KnnCostRegressor":
        X, y = table.X, table.cost
        ok = np.isfinite(y)
        X, y = X[ok], y[ok]
        if self.variant == "data_efficient":
            y = np.minimum(y, np.quantile(y, self.truncate_quantile))
        self.model_ = KNeighborsRegressor(n_neighbors=min(self.n_neighbors, len(y))).fit(X, y)
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        return self.model_.predict(table.X)


class JointLimitMargin(Feature):
    """How close a goal configuration is to its joint limits: min_j of the distance to the nearer
    limit, divided by the joint's range (0 = at a limit, 0.5 = centred)."""

    columns = ("joint_limit_margin",)

    def compute(self, context: FeatureContext) -> dict[str, np.ndarray]:
        lo, hi = context.robot.lower, context.robot.upper
        q = np.array([g.q for g in context.goal_set.goals], dtype=float)
        margin = np.minimum(q - lo, hi - q) / (hi - lo)
        return {"joint_limit_margin": margin.min(axis=1)}


@hookimpl
def harness_register_learners(register):
    register("knn_regression", KnnCostRegressor)


@hookimpl
def harness_register_features(register):
    register("joint_limit_margin", JointLimitMargin)
