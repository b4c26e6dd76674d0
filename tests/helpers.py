"""Helpers shared by the tests, imported one way: ``from tests.helpers import ...``.

(``tests`` resolves from the repository root, which pytest puts on ``sys.path``: ``pythonpath``
in ``pyproject.toml``.) Fixtures stay in the conftests; what is here is plain functions and data:

* running the real CLI in a subprocess (:func:`run_harness`) and writing a suite file
  (:func:`write_suite`);
* a leaderboard's results without its timings (:func:`leaderboard_results`), for comparing runs;
* store rows with distinct keys (:func:`make_row`, :func:`key`);
* synthetic goal tables, run tables, tiny learners and a suite for the report tests, evaluated by
  the real protocol (:mod:`harness.evaluation`) — nothing here runs an optimizer.

Domain-specific builders stay beside their tests (``tests/learners/helpers.py``,
``tests/stats/synthetic.py``, ``tests/features/feature_world.py``); ``tests/fakes/`` is a plugin
*site* put on ``sys.path``/``PYTHONPATH`` for subprocesses and workers, not a helper module.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd

from harness.api import Choice, GoalTable, Learner
from harness.evaluation import MethodRun
from harness.store import RUN_COLUMNS
from harness.suite import Suite

REPO = Path(__file__).resolve().parents[1]


def run_harness(*args, env=None, cwd=None, timeout=300):
    """Run the real CLI in a subprocess, as a user would."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "harness", *map(str, args)],
        capture_output=True, text=True, env=full_env, cwd=cwd or REPO, timeout=timeout,
    )


def ctrl_c_as_in_a_terminal() -> None:
    """``preexec_fn`` of a child that a test interrupts with SIGINT: it starts with SIGINT's default
    disposition, as a terminal's foreground job does. Tests run from a shell's background job
    inherit SIGINT ignored, and Python keeps an inherited SIG_IGN, so the child would never see
    the Ctrl-C the test sends."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for_file(path: str, timeout_s: float = 60.0) -> bool:
    """Block until ``path`` exists (a task a test sends to a child process to keep it busy until
    the test says so; importable there, unlike a test module's functions). False on timeout."""
    import time

    deadline = time.monotonic() + timeout_s
    while not os.path.exists(path):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def write_suite(directory, text: str, name: str = "suite.yaml") -> Path:
    """``text`` written to ``directory/name``; the path."""
    path = Path(directory) / name
    path.write_text(text)
    return path


def tiny_panda_suite(name: str, replications: int = 1, report: str = "{figures: false}") -> str:
    """A real pipeline suite small enough for a test (2 + 2 situations, 8 yaws, 16 waypoints, 20
    iterations, two learners): the YAML text, for :func:`write_suite`."""
    return textwrap.dedent(f"""\
        name: {name}
        robot: panda
        replications: {replications}
        task:
          goal_set: {{yaw_samples: 8}}
        optimizer:
          plugin: goalset_chomp
          params: {{n_waypoints: 16, max_iterations: 20}}
        splits:
          train: {{count: 2, seed: 101}}
          test: {{count: 2, seed: 303}}
        experiments:
          - {{name: main, train: train, test: test}}
        methods:
          - {{learner: linear_regression}}
          - {{learner: oracle}}
        report: {report}
        """)


def leaderboard_results(board: dict) -> list:
    """The leaderboard's numbers without its timings (``fit_s``, ``choose_ms``, ...): what two runs of
    the same suite must agree on."""
    return [[{k: v for k, v in row.items() if not k.endswith(("_s", "_ms"))} for row in exp["rows"]]
            for exp in board["experiments"]]


# ---------------------------------------------------------------------------------------------
# Store rows
# ---------------------------------------------------------------------------------------------
def make_row(key: str, status: str = "converged", cost: float = 1.5) -> dict:
    """A complete run-table row (every ``RUN_COLUMNS`` key) for the store tests."""
    row = {c: "" for c in RUN_COLUMNS}
    row.update(run_key=key, situation_id="train/0", situation_key="s" * 64, split="train", yaw_index=3,
               yaw=0.5, final_yaw=0.6, goal_q="[0.0, 1.0]", cost=cost, cost_prior=1.0, cost_obstacle=cost - 1.0,
               status=status, iterations=12, wall_s=0.01, collision_free=True, error="", optimizer="fake",
               optimizer_version="1", init="straight_line")
    return row


def key(i: int) -> str:
    """A distinct, well-formed run key (SHA-256 hex) per integer."""
    return hashlib.sha256(str(i).encode()).hexdigest()


# ---------------------------------------------------------------------------------------------
# Synthetic inputs for the report tests
# ---------------------------------------------------------------------------------------------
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
    """The synthetic suite, validated without its plugins, and the path it was written to."""
    import yaml

    path = write_suite(tmp_path, text)
    return Suite.model_validate(yaml.safe_load(text)), str(path)
