"""Pairwise learning to rank goals within a situation: a linear RankSVM (named in the paper's §1)."""

from __future__ import annotations

import numpy as np
from harness_plugins.learners._common import (
    GoalLearner,
    clean_costs,
    fit_scaler,
    padded_index,
    situation_codes,
    standardise,
)

from harness import hookimpl
from harness.api import GoalTable

GAP_CAPS = [0.01, 0.03, 0.1, 0.3, 1.0]


class RankingLearner(GoalLearner):
    """Linear goal score ``wᵀ f_g`` learned from within-situation preferences; choose the lowest.

    Every pair of goals (i, j) of one training situation with different costs gives the example
    ``f_i − f_j`` labelled +1 if ``U_i > U_j`` (i is worse), −1 otherwise, in both orders (so the
    problem is symmetric and needs no intercept); a linear SVM without intercept on these difference
    vectors is the RankSVM of Herbrich et al. / Joachims. Only within-situation comparisons are
    made, so scene difficulty, which no choice can change, never enters the fit.

    Variants: ``vanilla`` uses every pair with unit weight. ``data_efficient`` uses the size of the
    preference, the relative gap ``δ = |U_i − U_j| / |U_min(s)|`` (in the unit of the metric, loss
    over min): a pair is weighted by ``min(δ / gap_cap, 1)``. Near-ties, whose order is mostly
    optimizer noise and costs little when got wrong, count less; every gap above the validated
    ``gap_cap`` counts the same, so — as with the regressors' truncation (§3.2.3b) — pairs involving
    high-cost outliers cannot dominate the fit. Weights are normalised to mean 1 so ``C`` keeps its
    meaning.

    Parameters
    ----------
    variant : {"vanilla", "data_efficient"}
    gap_cap : float or None
        Data-efficient variant only; ``None`` uses 0.1. Validated over :data:`GAP_CAPS`.
    C : float
        SVM regularisation (inverse strength), on standardised features.
    max_pairs : int
        Above this many pairs a seeded subsample (before doubling the orders) is used.
    random_state : int
        Seed of the pair subsample and of liblinear.

    Validation search (the core's, harness/evaluation.py): the data-efficient variant searches
    ``gap_cap`` over :data:`GAP_CAPS` by the validation loss over min (``loss_over_min``); vanilla
    has nothing to search.

    Attributes
    ----------
    coef_ : (d,) array
        w, on standardised features.
    scaler_ : feature standardiser
    n_pairs_ : int
        Pairs trained on (one order).
    """

    default_gap_cap = 0.1

    def __init__(self, variant: str = "vanilla", gap_cap: float | None = None, C: float = 1.0,
                 max_pairs: int = 20_000, random_state: int = 0):
        self.variant = variant
        self.gap_cap = gap_cap
        self.C = C
        self.max_pairs = max_pairs
        self.random_state = random_state

    @classmethod
    def hyperparameter_grid(cls, variant):
        return {"gap_cap": list(GAP_CAPS)} if variant == "data_efficient" else {}

    def _gap_cap(self) -> float | None:
        if self.variant == "vanilla":
            if self.gap_cap is not None:
                raise ValueError(
                    f"RankingLearner: the vanilla variant weighs every pair equally; gap_cap={self.gap_cap!r} "
                    "needs variant='data_efficient'"
                )
            return None
        cap = self.default_gap_cap if self.gap_cap is None else float(self.gap_cap)
        if not cap > 0:
            raise ValueError(f"RankingLearner: gap_cap must be > 0, got {self.gap_cap!r}")
        return cap

    def fit(self, table: GoalTable) -> RankingLearner:
        from sklearn.svm import LinearSVC  # here, not at the top: `harness validate` never fits (issue 19)

        X = self._fit_features(table)
        gap_cap = self._gap_cap()
        cost, keep = clean_costs(table)
        if not keep.any():
            raise ValueError("RankingLearner: every training run failed; nothing to fit")
        X, cost = X[keep], cost[keep]
        self.scaler_ = fit_scaler(X)
        Z = standardise(self.scaler_, X)
        codes, uniques = situation_codes(table.situation_ids[keep])

        first, second, gap = [], [], []
        for rows in padded_index(codes, len(uniques)):
            rows = rows[rows >= 0]
            i, j = np.triu_indices(len(rows), k=1)
            c = cost[rows]
            unit = max(float(np.abs(c.min())), 1e-12)
            first.append(rows[i])
            second.append(rows[j])
            gap.append(np.abs(c[i] - c[j]) / unit)
        i, j, gap = (np.concatenate(a) for a in (first, second, gap))
        use = gap > 0  # a tie states no preference
        i, j, gap = i[use], j[use], gap[use]
        if len(i) > self.max_pairs:
            pick = np.sort(np.random.default_rng(self.random_state).choice(len(i), self.max_pairs, replace=False))
            i, j, gap = i[pick], j[pick], gap[pick]
        self.n_pairs_ = len(i)
        if self.n_pairs_ == 0:
            self.coef_ = np.zeros(Z.shape[1])  # no preference seen: every goal scores the same
            return self

        D = Z[i] - Z[j]
        y = np.where(cost[i] > cost[j], 1, -1)
        weight = np.ones(len(i)) if gap_cap is None else np.minimum(gap / gap_cap, 1.0)
        weight = weight / weight.mean()
        svc = LinearSVC(C=self.C, fit_intercept=False, dual="auto", max_iter=20_000,
                        random_state=self.random_state)
        svc.fit(np.vstack([D, -D]), np.concatenate([y, -y]), sample_weight=np.concatenate([weight, weight]))
        self.coef_ = svc.coef_[0].copy()
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        X = self._features(table)
        return standardise(self.scaler_, X) @ self.coef_


@hookimpl
def harness_register_learners(register):
    register("ranking", RankingLearner)
