"""Speed of the goal-set stage and of the methods stage's expensive parts (docs/design.md §8: the Fig. 9 main
experiment from a cold cache in 60 s; measured here, never asserted in tests).

* ``build_worlds`` for 48 situations of the Fig. 9 training split, in the driver and through a
  2-worker process executor (fig9_main builds 228);
* one neural-net and one GP fit on a Fig. 9-sized training table (~1,150 rows, 8 features);
* the neural net's fit against its frozen dc21e00 copy (tests/learners/frozen_neural_net.py), alternated
  in one process at grid points of both variants, new/frozen printed (issue 19; the same weights, tested);
* every learner's per-situation score (as the validation search and the test choices call it) with
  the shortcuts against the library calls they replace (pandas' column selection, ``StandardScaler.transform``),
  alternated in one process, library/shortcut printed;
* the neural net's data-efficient validation search (3 x 3 x 5 = 45 fits), as the pipeline runs it;
* the driver's share of the methods stage on a Fig. 9-sized validation split (90 situations, 16
  goals, 30 feature columns): the low- and medium-cost rows selected in one go against each
  situation's selection concatenated, and a chosen row scored from the situation's prepared cells
  against cutting out its pandas row, alternated in one process, reference/fast printed.

Run with ``python -m pytest benchmarks/test_methods_bench.py``.
"""

import os
import time

import numpy as np
import pytest
from harness_plugins.learners import gaussian_process, ioc, linear, neural_net, ranking, svm
from harness_plugins.learners.gaussian_process import GaussianProcess
from harness_plugins.learners.neural_net import NeuralNet

from harness.api import GoalTable
from harness.checks import synthetic_goal_table
from harness.evaluation import evaluate_method
from harness.executors import make_executor
from harness.suite import load_suite
from harness.world.robot import load_robot
from harness.worlds import build_worlds
from tests.learners.frozen_neural_net import FrozenNeuralNet

NEURAL_NET_POINTS = [
    {"variant": "vanilla", "hidden_size": 8, "weight_decay": 1e-3},
    {"variant": "vanilla", "hidden_size": 16, "weight_decay": 1e-2},
    {"variant": "vanilla", "hidden_size": 32, "weight_decay": 1e-1},
    {"variant": "data_efficient", "hidden_size": 8, "weight_decay": 1e-2, "truncate_quantile": 0.3},
    {"variant": "data_efficient", "hidden_size": 32, "weight_decay": 1e-3, "truncate_quantile": 0.9},
]


@pytest.fixture(scope="module")
def fig9_train():
    suite = load_suite("scenarios/fig9_main.yaml")
    splits = {"train": suite.splits["train"].model_copy(update={"count": 48})}
    return suite.model_copy(update={"splits": {**suite.splits, **splits}}), load_robot("panda")


@pytest.fixture(scope="module")
def tables():
    train = synthetic_goal_table(130, n_features=8, noise=0.05, seed=1)
    validation = synthetic_goal_table(30, n_features=8, noise=0.05, seed=2, split="validation")
    test = synthetic_goal_table(30, n_features=8, noise=0.05, seed=3, split="test")
    return train, validation, test


def test_goal_sets_in_the_driver(benchmark, fig9_train):
    suite, robot = fig9_train
    benchmark.pedantic(build_worlds, args=(suite, robot, None, ["train"]), rounds=1, iterations=1)


def test_goal_sets_two_process_workers(benchmark, fig9_train):
    suite, robot = fig9_train

    def build():
        with make_executor("process", workers=2) as ex:  # worker start-up included, as in a run
            return build_worlds(suite, robot, None, ["train"], executor=ex)

    benchmark.pedantic(build, rounds=1, iterations=1)


def test_neural_net_fit(benchmark, tables):
    NeuralNet().fit(tables[0])  # torch's one-off set-up outside the timing
    benchmark(NeuralNet(hidden_size=16).fit, tables[0])


def test_neural_net_fit_against_frozen(benchmark, tables):
    """Per-fit time of the current and the frozen dc21e00 fit, alternated round by round so that other
    load on the machine hits both alike; the benchmark itself times the current fits of a round."""
    train = tables[0]
    NeuralNet().fit(train)  # torch's one-off set-up outside the timing
    times = {"new": {}, "frozen": {}}

    def one_round(cls, key):
        for i, params in enumerate(NEURAL_NET_POINTS):
            start = time.perf_counter()
            cls(**params).fit(train)
            times[key].setdefault(i, []).append(time.perf_counter() - start)

    for _ in range(3):
        one_round(FrozenNeuralNet, "frozen")
        one_round(NeuralNet, "new")
    benchmark.pedantic(one_round, args=(NeuralNet, "new"), rounds=3, iterations=1,
                       setup=lambda: one_round(FrozenNeuralNet, "frozen"))
    print(f"\nneural-net fit, {len(train.frame)} rows, median of {len(times['new'][0])} alternated rounds "
          f"(load {os.getloadavg()[0]:.1f}):")
    for i, params in enumerate(NEURAL_NET_POINTS):
        new, old = np.median(times["new"][i]), np.median(times["frozen"][i])
        print(f"  {params}: frozen {old * 1e3:.1f} ms, new {new * 1e3:.1f} ms, new/frozen {new / old:.3f}")
        benchmark.extra_info[f"new_over_frozen_{i}"] = round(new / old, 3)


def test_gaussian_process_fit(benchmark, tables):
    benchmark.pedantic(GaussianProcess().fit, args=(tables[0],), rounds=3, iterations=1)


def test_neural_net_data_efficient_search(benchmark, tables):
    train, validation, test = tables
    grid = NeuralNet.hyperparameter_grid("data_efficient")
    benchmark.pedantic(evaluate_method, args=(NeuralNet, "neural_net", "data_efficient", {}, grid, train,
                                              validation, test, None, 0), rounds=1, iterations=1)


SCORED = [(svm, "SvmLearner"), (ioc, "IocLearner"), (ranking, "RankingLearner"), (linear, "LinearRegression"),
          (gaussian_process, "GaussianProcess"), (neural_net, "NeuralNet")]


def test_scoring_shortcuts_against_library_calls(benchmark, tables, monkeypatch):
    """Per-situation scores of every learner over the test split's situations (outcomes hidden), with
    ``GoalTable.matrix`` and ``_common.standardise`` and with pandas' column selection and
    ``StandardScaler.transform`` swapped back in, alternated; the benchmark times one shortcut pass over all learners."""
    train, _, test = tables
    subs = [sub.without_outcomes() for _, sub in test.groups()]
    fitted = [(module, getattr(module, name)().fit(train)) for module, name in SCORED]

    def one_pass(module, learner):
        method = getattr(learner, "decision_function", learner.score)
        for sub in subs:
            method(sub)

    def library(module):
        monkeypatch.setattr(GoalTable, "matrix",
                            lambda table, columns: table.frame.loc[:, list(columns)].to_numpy(dtype=float))
        if hasattr(module, "standardise"):
            monkeypatch.setattr(module, "standardise", lambda scaler, X: scaler.transform(X))

    times: dict = {}
    for _ in range(5):
        for module, learner in fitted:
            for key in ("library", "shortcut"):
                if key == "library":
                    library(module)
                start = time.perf_counter()
                one_pass(module, learner)
                times.setdefault((type(learner).__name__, key), []).append(time.perf_counter() - start)
                monkeypatch.undo()
    benchmark.pedantic(lambda: [one_pass(m, lrn) for m, lrn in fitted], rounds=3, iterations=1)
    print(f"\nper-situation score, {len(subs)} situations, median of 5 alternated passes (load {os.getloadavg()[0]:.1f}):")
    for _, name in SCORED:
        old, new = (np.median(times[(name, k)]) / len(subs) for k in ("library", "shortcut"))
        print(f"  {name}: library calls {old * 1e6:.0f} us, shortcuts {new * 1e6:.0f} us, {old / new:.2f}x")
        benchmark.extra_info[f"{name}_library_over_shortcut"] = round(old / new, 2)


def test_driver_scoring_against_pandas_rows(benchmark):
    import pandas as pd

    from harness.api import Choice
    from harness.evaluation import LOW_MEDIUM_QUANTILE, _LowCostRows, _prepare_validation, score_prepared

    table = synthetic_goal_table(90, goals=(16, 16), n_features=30, noise=0.05, seed=4, split="validation")
    situations = _prepare_validation(table)
    choices = [Choice(row=k % len(s.frame)) for k, s in enumerate(situations)]

    def low_cost_reference():
        cut = float(np.quantile(np.concatenate([s.costs[s.ok] for s in situations]), LOW_MEDIUM_QUANTILE))
        keep = [s.ok & (s.costs <= cut) for s in situations]
        frame = pd.concat([s.frame[k] for s, k in zip(situations, keep) if k.any()], ignore_index=True)
        return GoalTable(frame, table.feature_columns, None, table.extras).without_outcomes()

    def rows_reference():  # the cells score_prepared reads, from a pandas row as it once did
        for s, c in zip(situations, choices):
            row = s.frame.iloc[c.row]
            int(row["yaw_index"]), float(row["cost"]), str(row["status"])
            for column in ("collision_free", "wall_s", "run_key"):
                if column in s.frame.columns:
                    row[column]

    def rows_fast():
        for s, c in zip(situations, choices):
            score_prepared(s, c, None)

    times: dict = {}
    for _ in range(5):
        for name, fn in (("low_cost_reference", low_cost_reference),
                         ("low_cost", lambda: _LowCostRows.of(situations, table)),
                         ("rows_reference", rows_reference), ("rows", rows_fast)):
            start = time.perf_counter()
            fn()
            times.setdefault(name, []).append(time.perf_counter() - start)
    benchmark.pedantic(lambda: (_LowCostRows.of(situations, table), rows_fast()), rounds=3, iterations=1)
    low = [np.median(times[k]) for k in ("low_cost_reference", "low_cost")]
    rows = [np.median(times[k]) / len(situations) for k in ("rows_reference", "rows")]
    print(f"\nlow- and medium-cost rows of {len(situations)} situations: per situation {low[0] * 1e3:.1f} ms, "
          f"in one go {low[1] * 1e3:.1f} ms ({low[0] / low[1]:.1f}x); a chosen row: pandas row {rows[0] * 1e6:.0f} us "
          f"(its cells only), prepared cells {rows[1] * 1e6:.0f} us (the whole score; {rows[0] / rows[1]:.1f}x)")
    benchmark.extra_info.update(low_cost_reference_over_fast=round(low[0] / low[1], 2),
                                row_reference_over_fast=round(rows[0] / rows[1], 2))
