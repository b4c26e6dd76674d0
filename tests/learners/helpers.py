"""Helpers of the learner tests: synthetic tables with known answers and the paper's metric."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.api import GoalTable, Learner
from harness.checks import synthetic_goal_table

LINEAR_WEIGHTS = np.array([1.0, -0.7, 0.5, 0.3])


@dataclass
class Outcome:
    mean_loss_pct: float  # mean over situations of (U_chosen − U_min) / U_min, in percent
    best_rate: float  # fraction of situations where the chosen goal is the minimum-cost one


def evaluate(learner: Learner, test: GoalTable, seed: int = 0) -> Outcome:
    """Choose in every test situation (outcomes hidden) and score by loss over the minimum."""
    losses, best = [], []
    for i, (_, sub) in enumerate(test.groups()):
        cost = sub.cost
        rows = sub if learner.needs_outcomes else sub.without_outcomes()
        choice = learner.choose(rows, np.random.default_rng([seed, i]))
        u_min = np.nanmin(cost)
        if choice.probabilities is not None:  # the random baseline: its exact expectation
            p = np.asarray(choice.probabilities, dtype=float)
            losses.append(float(p @ (cost - u_min)) / u_min)
            best.append(float(p @ (cost == u_min)))
            continue
        losses.append((cost[choice.row] - u_min) / u_min)
        best.append(cost[choice.row] == u_min)
    return Outcome(100.0 * float(np.mean(losses)), float(np.mean(best)))


def make_linear_tables() -> tuple[GoalTable, GoalTable]:
    """Cost = scene difficulty + wᵀf + small noise: the best goal is the argmin of wᵀf."""
    train = synthetic_goal_table(60, weights=LINEAR_WEIGHTS, noise=0.01, seed=11)
    test = synthetic_goal_table(80, weights=LINEAR_WEIGHTS, noise=0.01, seed=12, split="test")
    return train, test


def make_outlier_tables() -> tuple[GoalTable, GoalTable]:
    """The linear cost, but 3 % of the training runs (at random) cost 1000 more, as a run stuck
    in a bad basin does; the test situations have the plain linear cost."""

    def cost(X, base):
        stuck = np.random.default_rng(7).random(len(X)) < 0.03
        return base + X @ LINEAR_WEIGHTS + np.where(stuck, 1000.0, 0.0)

    train = synthetic_goal_table(60, cost=cost, noise=0.01, seed=21)
    test = synthetic_goal_table(60, weights=LINEAR_WEIGHTS, noise=0.01, seed=22, split="test")
    return train, test
