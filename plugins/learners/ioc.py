"""Inverse optimal control by Maximum Margin Planning (paper §3.2.2, eqs. 5-7)."""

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

REGULARIZATIONS = [1e-3, 3e-3, 1e-2, 3e-2, 1e-1, 3e-1, 1.0]


class IocLearner(GoalLearner):
    """Linear goal cost ``c(g) = wᵀ f_g`` under which each training situation's best goal (the "expert")
    is cheapest by a structured margin; choose ``argmin_g wᵀ f_g``.

    Objective (eq. 5, averaged rather than summed over the S situations, i.e. λ is per situation)::

        J(w) = 1/S Σ_s [ wᵀ f_exp(s) − min_i ( wᵀ f_i(s) − l(g_i, g_exp) ) ] + λ/2 ‖w‖²

    minimised by the subgradient step of eqs. 6-7,
    ``w ← w − α_t ( 1/S Σ_s (f_exp(s) − f_{g*(s)}) + λ w )`` with ``g*(s)`` the loss-augmented argmin (7).
    J is λ-strongly convex, so the step is α_t = 1/(λ t) (Pegasos) and the returned weights are the
    average of the iterates of the second half: deterministic and stable.

    Margins: ``vanilla`` ``l = ‖f_g − f_exp‖²`` (the paper's, in standardised feature space — the
    space the core's domain adaptation already produces); ``data_efficient`` the true cost difference
    ``l = (U(g) − U(g_exp)) / Ū ≥ 0`` (the paper prints it with the opposite sign; a margin must be
    non-negative, docs/design.md §5), measured in units of Ū, the median over training situations of the
    best cost, so λ means the same whatever the cost's unit.

    Parameters
    ----------
    variant : {"vanilla", "data_efficient"}
    regularization : float
        λ. With a cost margin, scaling the margin and λ are equivalent, so this is the one knob.

    Validation search (the core's, harness/evaluation.py): both variants search ``regularization``
    over :data:`REGULARIZATIONS` by the validation loss over min (``loss_over_min``), so neither
    variant runs with an untuned λ (issue 15 item 3).
    n_iter : int
        Subgradient iterations.
    random_state : int
        Unused (the algorithm is deterministic); kept for a uniform learner signature.

    Attributes
    ----------
    coef_ : (d,) array
        w, on standardised features.
    scaler_ : feature standardiser
    cost_unit_ : float
        Ū (1.0 for vanilla).
    objective_ : float
        J at the returned weights.
    expert_rate_ : float
        Fraction of training situations whose expert is the argmin of the returned cost.
    """

    def __init__(self, variant: str = "vanilla", regularization: float = 1e-3, n_iter: int = 500,
                 random_state: int = 0):
        self.variant = variant
        self.regularization = regularization
        self.n_iter = n_iter
        self.random_state = random_state

    @classmethod
    def hyperparameter_grid(cls, variant):
        return {"regularization": list(REGULARIZATIONS)}

    def fit(self, table: GoalTable) -> IocLearner:
        X = self._fit_features(table)
        lam = float(self.regularization)
        if not lam > 0:
            raise ValueError(f"IocLearner: regularization must be > 0, got {self.regularization!r}")
        cost, keep = clean_costs(table)
        if not keep.any():
            raise ValueError("IocLearner: every training run failed; nothing to fit")
        X, cost = X[keep], cost[keep]
        self.scaler_ = fit_scaler(X)
        Z = standardise(self.scaler_, X)
        codes, uniques = situation_codes(table.situation_ids[keep])
        index = padded_index(codes, len(uniques))
        valid = index >= 0
        F = np.where(valid[..., None], Z[index], 0.0)  # (S, G, d)
        padded_cost = np.where(valid, cost[index], np.inf)
        expert = np.argmin(padded_cost, axis=1)  # first best goal on ties
        rows = np.arange(len(uniques))
        f_exp = F[rows, expert]  # (S, d)

        if self.variant == "vanilla":
            self.cost_unit_ = 1.0
            margin = np.sum((F - f_exp[:, None, :]) ** 2, axis=2)
        else:
            best = padded_cost[rows, expert]
            unit = float(np.median(np.abs(best)))
            self.cost_unit_ = unit if unit > 0 else 1.0
            margin = (padded_cost - best[:, None]) / self.cost_unit_
        margin = np.where(valid, margin, 0.0)

        def augmented_argmin(w: np.ndarray) -> np.ndarray:
            s = F @ w - margin
            return np.argmin(np.where(valid, s, np.inf), axis=1)  # eq. 7

        w = np.zeros(Z.shape[1])
        w_sum = np.zeros_like(w)
        n_iter = int(self.n_iter)
        start_avg = n_iter // 2
        for t in range(1, n_iter + 1):
            star = augmented_argmin(w)
            grad = (f_exp - F[rows, star]).mean(axis=0) + lam * w  # eq. 6
            w = w - grad / (lam * t)
            if t > start_avg:
                w_sum += w
        self.coef_ = w_sum / max(n_iter - start_avg, 1)

        star = augmented_argmin(self.coef_)
        hinge = f_exp @ self.coef_ - (F[rows, star] @ self.coef_ - margin[rows, star])
        self.objective_ = float(hinge.mean() + 0.5 * lam * self.coef_ @ self.coef_)
        plain = np.argmin(np.where(valid, F @ self.coef_, np.inf), axis=1)
        self.expert_rate_ = float(np.mean(padded_cost[rows, plain] <= padded_cost[rows, expert]))
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        X = self._features(table)
        return standardise(self.scaler_, X) @ self.coef_


@hookimpl
def harness_register_learners(register):
    register("ioc", IocLearner)
