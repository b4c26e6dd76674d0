"""Fixtures for the report tests; the synthetic builders live in tests/helpers.py."""

from __future__ import annotations

import pytest

from harness.evaluation import evaluate_experiment

from tests.helpers import METHODS, goal_table, synthetic_runner


@pytest.fixture(scope="session")
def tables():
    return {
        "train": goal_table("train", 12, seed=1),
        "validation": goal_table("validation", 6, seed=2),
        "test": goal_table("test", 8, seed=3, fail_all=5, fail_some=True),
    }


@pytest.fixture(scope="session")
def main_experiment(tables):
    exp = type("Exp", (), {"name": "main", "similarity": None, "goal_counts": [1, 2, 4, 8]})()
    return evaluate_experiment(exp, METHODS, tables["train"], tables["validation"], tables["test"],
                               synthetic_runner, seed=0)


@pytest.fixture(scope="session")
def similarity_experiments(tables):
    """Fig. 8 style: the same test set, training sets further and further away."""
    out = []
    for i, sim in enumerate((0.0, 0.5, 1.0)):
        train = goal_table("train", 6, seed=10 + i)
        exp = type("Exp", (), {"name": f"far_{i}", "similarity": sim, "goal_counts": None})()
        out.append(evaluate_experiment(exp, METHODS[:3], train, tables["validation"], tables["test"],
                                       synthetic_runner, seed=0))
    return out


@pytest.fixture
def dataset():
    return {"situations": {"train": 12, "validation": 6, "test": 8}, "optimizer_runs": 208, "cached_runs": 8,
            "wall_s": 3.5}
