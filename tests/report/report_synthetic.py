"""Synthetic inputs for the report tests: fake GoalTables and run tables, tiny fake learners, and
experiments evaluated by the real protocol (harness.evaluation). Nothing here runs an optimizer."""

from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd

from harness.api import Choice, GoalTable, Learner
from harness.evaluation import MethodRun
from harness.suite import Suite

N_GOALS = 8


def goal_table(split: str, n_situations: int, seed: int, fail_all: int | None = None,
               fail_some: bool = False) -> GoalTable:
    """Cost = 10 + 4·f0 + noise, with a few huge outliers (what truncation is for, paper Fig. 6)."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n_situations):
        sid = f"{split}/{s}"
        f0 = rng.uniform(0, 1, N_GOALS)
        f1 = rng.uniform(0, 1, N_GOALS)
        cost = 10.0 + 4.0 * f0 + rng.normal(0, 0.3, N_GOALS)
        cost[rng.uniform(size=N_GOALS) < 0.15] += 200.0
        if fail_some and s == 0:
            f0[0] = -5.0  # irresistible to any model with a positive slope on f0; its run fails below
        for k in range(N_GOALS):
            status = "converged"
            if fail_all is not None and s == fail_all:
                status = "diverged"
            elif fail_some and s == 0 and k == 0:
                status = "error"  # the goal the regressors pick fails: a failed choice
            rows.append({"situation_id": sid, "split": split, "yaw_index": k, "yaw": 2 * np.pi * k / N_GOALS,
                         "f0": f0[k], "f1": f1[k], "desc_0": float(s), "desc_1": float(seed),
                         "cost": cost[k], "status": status, "collision_free": status == "converged",
                         "run_key": f"{sid}#{k}", "wall_s": 0.02})
    return GoalTable(pd.DataFrame(rows), ("f0", "f1"))


def runs_table(*tables: GoalTable) -> pd.DataFrame:
    """The run table (runs.csv columns that the report reads) for the given goal tables."""
    parts = []
    for t in tables:
        f = t.frame
        parts.append(pd.DataFrame({
            "run_key": f["run_key"], "situation_id": f["situation_id"], "situation_key": f["situation_id"],
            "split": f["split"], "yaw_index": f["yaw_index"], "yaw": f["yaw"], "final_yaw": f["yaw"],
            "cost": f["cost"], "status": f["status"], "wall_s": f["wall_s"],
            "collision_free": f["collision_free"], "init": "straight_line",
        }))
    return pd.concat(parts, ignore_index=True)


class LinearCost(Learner):
    """argmin-regression with least squares on (optionally truncated) costs (paper §3.2.3)."""

    predicts_cost = True

    def __init__(self, variant=None, truncate=None):
        self.variant = variant
        self.truncate = truncate

    @classmethod
    def hyperparameter_grid(cls, variant):
        return {"truncate": [12.0, 14.0, 20.0, 50.0]} if variant == "data_efficient" else {}

    def fit(self, table):
        y = table.cost if self.truncate is None else np.minimum(table.cost, self.truncate)
        X = np.c_[table.X, np.ones(len(y))]
        self.w_ = np.linalg.lstsq(X, y, rcond=None)[0]
        return self

    def score(self, table):
        return np.c_[table.X, np.ones(len(table.frame))] @ self.w_


class RandomGoal(Learner):
    variants = (None,)

    def __init__(self, variant=None):
        self.variant = variant

    def fit(self, table):
        return self

    def choose(self, rows, rng):
        return Choice(row=int(rng.integers(len(rows.frame))))


class Oracle(RandomGoal):
    needs_outcomes = True

    def choose(self, rows, rng):
        ok = rows.frame["status"].isin(["converged", "max_iterations"]).to_numpy()
        return Choice(row=int(np.argmin(np.where(ok, rows.frame["cost"].to_numpy(), np.inf))))


class ReuseTrajectory(RandomGoal):
    def choose(self, rows, rng):
        return Choice(init_trajectory=np.zeros((8, 7)), note="nearest training situation's best trajectory")


def synthetic_runner(situation_id, init):
    """Pretends to optimise from a trajectory: deterministic cost from the situation id."""
    k = int(situation_id.split("/")[-1])
    return {"cost": 10.5 + 0.5 * k, "collision_free": True, "status": "converged", "run_key": f"nn:{situation_id}",
            "wall_s": 0.03}


METHODS = [
    (LinearCost, MethodRun("linear_regression", "vanilla")),
    (LinearCost, MethodRun("linear_regression", "data_efficient", {}, LinearCost.hyperparameter_grid("data_efficient"))),
    (RandomGoal, MethodRun("random")),
    (Oracle, MethodRun("oracle")),
    (ReuseTrajectory, MethodRun("nearest_neighbour")),
]

SUITE_YAML = textwrap.dedent("""\
    name: synthetic
    description: synthetic data for the report tests
    splits:
      train: {count: 12, seed: 1}
      validation: {count: 6, seed: 2}
      test: {count: 8, seed: 3}
      test_far: {count: 8, seed: 4, derive_from: test}
    experiments:
      - {name: main, train: train, validation: validation, test: test, goal_counts: [1, 2, 4, 8]}
    methods:
      - {learner: linear_regression, variants: [vanilla, data_efficient]}
      - {learner: random}
      - {learner: oracle}
      - {learner: nearest_neighbour}
    report: {bootstrap: 300, seed: 0, polar_situation: 1}
""")


def make_suite(tmp_path, text: str = SUITE_YAML) -> tuple[Suite, str]:
    import yaml

    path = tmp_path / "suite.yaml"
    path.write_text(text)
    return Suite.model_validate(yaml.safe_load(text)), str(path)
