"""Classification of good goals with a linear SVM (paper §3.2.1)."""

from __future__ import annotations

import numpy as np
from harness_plugins.learners._common import (
    GoalLearner,
    clean_costs,
    fit_scaler,
    situation_codes,
    situation_minimum,
    standardise,
)

from harness import hookimpl
from harness.api import Choice, GoalTable

WITHIN_PCTS = [1, 2, 5, 10, 20, 50]
CS = [0.01, 0.1, 1.0, 10.0]


class SvmLearner(GoalLearner):
    """Linear SVM predicting whether a goal is (near-)optimal; choose at random among predicted positives.

    Labels (§3.2.1): ``vanilla`` marks the minimum-cost goal of every training situation 1 and all
    others 0; ``data_efficient`` marks every goal within ``within_pct`` percent of its situation's
    minimum, ``U(g) ≤ U_min + |U_min| · within_pct / 100``. Classes are weighted inversely to their
    frequency (there is about one positive per situation). In a new situation the choice is uniform
    (with the caller's ``rng``) among the goals the classifier predicts positive, and among all goals
    when it predicts none ("the classifier has not given the optimizer any information").

    Parameters
    ----------
    variant : {"vanilla", "data_efficient"}
    within_pct : float or None
        Data-efficient variant only; ``None`` uses 10. Validated over :data:`WITHIN_PCTS`.
    C : float
        SVM regularisation (inverse strength), on standardised features.
    random_state : int
        Seed of liblinear's coordinate descent.

    Validation search (the core's, harness/evaluation.py), by the validation loss over min
    (``loss_over_min``): both variants search ``C`` over :data:`CS`; data-efficient searches
    ``within_pct`` over :data:`WITHIN_PCTS` jointly with it (issue 15 item 3).

    Attributes
    ----------
    svc_ : fitted ``sklearn.svm.LinearSVC`` (None when the training labels are all equal)
    constant_label_ : bool or None
        The label predicted everywhere when the training labels are all equal.
    scaler_ : feature standardiser
    n_positive_ : int
        Positive training labels.
    """

    default_within_pct = 10.0

    def __init__(self, variant: str = "vanilla", within_pct: float | None = None, C: float = 1.0,
                 random_state: int = 0):
        self.variant = variant
        self.within_pct = within_pct
        self.C = C
        self.random_state = random_state

    @classmethod
    def hyperparameter_grid(cls, variant):
        grid = {"C": list(CS)}
        if variant == "data_efficient":
            grid["within_pct"] = list(WITHIN_PCTS)
        return grid

    def _labels(self, cost: np.ndarray, codes: np.ndarray, n_groups: int) -> np.ndarray:
        best = situation_minimum(cost, codes, n_groups)
        if self.variant == "vanilla":
            if self.within_pct is not None:
                raise ValueError(
                    "SvmLearner: the vanilla variant labels only the best goal (paper §3.2.1a); "
                    f"within_pct={self.within_pct!r} needs variant='data_efficient'"
                )
            return cost <= best
        pct = self.default_within_pct if self.within_pct is None else float(self.within_pct)
        if pct < 0:
            raise ValueError(f"SvmLearner: within_pct must be >= 0, got {pct!r}")
        return cost <= best + np.abs(best) * pct / 100.0

    def fit(self, table: GoalTable) -> SvmLearner:
        from sklearn.svm import LinearSVC  # here, not at the top: `harness validate` never fits (issue 19)

        X = self._fit_features(table)
        cost, keep = clean_costs(table)
        if not keep.any():
            raise ValueError("SvmLearner: every training run failed; nothing to fit")
        X, cost = X[keep], cost[keep]
        codes, uniques = situation_codes(table.situation_ids[keep])
        y = self._labels(cost, codes, len(uniques))
        self.n_positive_ = int(y.sum())
        self.scaler_ = fit_scaler(X)
        if y.all() or not y.any():
            self.svc_, self.constant_label_ = None, bool(y[0])
            return self
        self.constant_label_ = None
        self.svc_ = LinearSVC(
            C=self.C, class_weight="balanced", dual="auto", max_iter=20_000, random_state=self.random_state
        ).fit(standardise(self.scaler_, X), y.astype(int))
        return self

    def decision_function(self, table: GoalTable) -> np.ndarray:
        """Signed distance to the separating hyperplane; > 0 means predicted (near-)optimal."""
        X = self._features(table)
        if self.svc_ is None:
            return np.full(len(X), 1.0 if self.constant_label_ else -1.0)
        return self.svc_.decision_function(standardise(self.scaler_, X))

    def score(self, table: GoalTable) -> np.ndarray:
        return -self.decision_function(table)

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        positive = np.flatnonzero(self.decision_function(rows) > 0)
        if len(positive):
            return Choice(row=int(rng.choice(positive)), note=f"{len(positive)} predicted positive")
        return Choice(row=int(rng.integers(len(rows.frame))), note="no goal predicted positive: uniform")


@hookimpl
def harness_register_learners(register):
    register("svm", SvmLearner)
