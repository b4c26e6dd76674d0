"""Every built-in learner passes check_learner, is registered under its name, and check_learner
catches the contract violations it promises to catch."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pytest
import torch

from harness.api import Choice, Learner
from harness.checks import check_learner, synthetic_goal_table
from harness.plugins import PluginManager

MODULES = {
    "svm": "harness_plugins.learners.svm",
    "ioc": "harness_plugins.learners.ioc",
    "linear_regression": "harness_plugins.learners.linear",
    "gaussian_process": "harness_plugins.learners.gaussian_process",
    "neural_net": "harness_plugins.learners.neural_net",
    "ranking": "harness_plugins.learners.ranking",
    "baselines": "harness_plugins.learners.baselines",
}
LEARNERS = ["svm", "ioc", "linear_regression", "gaussian_process", "neural_net", "ranking"]
BASELINES = ["random", "random_draw", "nearest_neighbour", "nearest_neighbour_goal", "oracle", "shortest_distance",
             "cheapest_straight_line"]


@pytest.fixture(scope="module")
def registry():
    manager = PluginManager(strict=True)
    for name, module in MODULES.items():
        manager.register_module(importlib.import_module(module), name=name)
    return manager


def test_entry_points_point_at_the_learner_modules():
    eps = {ep.name: ep.value for ep in importlib.metadata.entry_points(group="harness")}
    for name, module in MODULES.items():
        assert eps.get(name) == module


def test_every_method_is_registered_under_its_name(registry):
    assert set(registry.names("learners")) == set(LEARNERS) | set(BASELINES)
    for name in LEARNERS:
        assert registry.get("learners", name).factory.variants == ("vanilla", "data_efficient")
    for name in BASELINES:
        assert registry.get("learners", name).factory.variants == (None,)


@pytest.mark.parametrize("name", LEARNERS + BASELINES)
def test_builtin_passes_check_learner(name, registry):
    factory = registry.get("learners", name).factory
    assert check_learner(factory) == list(factory.variants)


def test_grids_and_defaults_are_declared(registry):
    grid = {name: {v: registry.get("learners", name).factory.hyperparameter_grid(v)
                   for v in registry.get("learners", name).factory.variants} for name in LEARNERS}
    # issue 15 item 3: the SVM's C and IOC's regularisation are validated for both variants
    assert grid["svm"] == {"vanilla": {"C": [0.01, 0.1, 1.0, 10.0]},
                           "data_efficient": {"C": [0.01, 0.1, 1.0, 10.0], "within_pct": [1, 2, 5, 10, 20, 50]}}
    assert set(grid["ioc"]["vanilla"]) == set(grid["ioc"]["data_efficient"]) == {"regularization"}
    for name in ("linear_regression", "gaussian_process"):
        assert grid[name]["vanilla"] == {}
        assert set(grid[name]["data_efficient"]) == {"truncate_quantile"}
        assert grid[name]["data_efficient"]["truncate_quantile"][-1] == 1.0
    assert set(grid["neural_net"]["vanilla"]) == {"hidden_size", "weight_decay"}
    assert set(grid["neural_net"]["data_efficient"]) == {"hidden_size", "weight_decay", "truncate_quantile"}
    assert set(grid["ranking"]["data_efficient"]) == {"gap_cap"}
    criterion = {name: {v: registry.get("learners", name).factory.validation_criterion(v)
                        for v in ("vanilla", "data_efficient")} for name in LEARNERS}
    for name in ("linear_regression", "gaussian_process", "neural_net"):  # paper Fig. 6: the regressors' threshold
        assert criterion[name] == {"vanilla": "loss_over_min", "data_efficient": "low_cost_fit_error"}
    for name in ("svm", "ioc", "ranking"):
        assert set(criterion[name].values()) == {"loss_over_min"}


def test_neural_net_restores_torch_global_state():
    from harness_plugins.learners.neural_net import NeuralNet

    threads, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    state = torch.random.get_rng_state()
    NeuralNet(max_iter=5).fit(synthetic_goal_table(5, seed=1))
    assert torch.get_num_threads() == threads
    assert torch.are_deterministic_algorithms_enabled() == deterministic
    assert torch.equal(torch.random.get_rng_state(), state)


@pytest.mark.parametrize("before", [(False, False), (True, True)], ids=["off", "on-warn-only"])
def test_neural_net_fits_with_deterministic_algorithms_and_restores_the_callers_mode(before, monkeypatch):
    from harness_plugins.learners.neural_net import NeuralNet

    seen = []
    step = torch.optim.LBFGS.step

    def recording_step(self, closure):
        seen.append((torch.are_deterministic_algorithms_enabled(),
                     torch.is_deterministic_algorithms_warn_only_enabled()))
        return step(self, closure)

    monkeypatch.setattr(torch.optim.LBFGS, "step", recording_step)
    mode, warn_only = torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled()
    torch.use_deterministic_algorithms(before[0], warn_only=before[1])
    try:
        NeuralNet(max_iter=5).fit(synthetic_goal_table(5, seed=1))
        after = (torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled())
    finally:
        torch.use_deterministic_algorithms(mode, warn_only=warn_only)
    assert seen == [(True, False)]  # the fit's optimizer ran in deterministic mode, errors not warnings
    assert after == before


def test_neural_net_seed_changes_the_fit_but_a_rerun_does_not():
    from harness_plugins.learners.neural_net import NeuralNet

    table = synthetic_goal_table(8, seed=2)
    a, b = NeuralNet(random_state=0).fit(table), NeuralNet(random_state=0).fit(table)
    c = NeuralNet(random_state=1).fit(table)
    np.testing.assert_array_equal(a.W1_, b.W1_)
    assert not np.array_equal(a.W1_, c.W1_)


# ------------------------------------------------------------------------------------------
# check_learner catches broken learners
# ------------------------------------------------------------------------------------------
class _Good(Learner):
    variants = ("vanilla",)

    def __init__(self, variant="vanilla", alpha=1.0):
        self.variant = variant
        self.alpha = alpha

    def fit(self, table):
        self.n_rows_ = len(table.frame)
        return self

    def score(self, table):
        return table.X[:, 0]


class _NoSelf(_Good):
    def fit(self, table):
        super().fit(table)


class _BadAttribute(_Good):
    def fit(self, table):
        self.weights = np.zeros(3)
        return super().fit(table)


class _MutatesInput(_Good):
    def fit(self, table):
        table.frame["cost"] = 0.0
        return super().fit(table)


class _AltersParam(_Good):
    def __init__(self, variant="vanilla", alpha=1.0):
        self.variant = variant
        self.alpha = float(alpha) * 2


class _GlobalRandom(_Good):
    def choose(self, rows, rng):
        return Choice(row=int(np.random.randint(len(rows.frame))))


class _OutOfRange(_Good):
    def choose(self, rows, rng):
        return Choice(row=len(rows.frame))


class _BadGrid(_Good):
    @classmethod
    def hyperparameter_grid(cls, variant):
        return {"beta": [1, 2]}


class _WrongScoreShape(_Good):
    def score(self, table):
        return np.zeros(len(table.frame) + 1)


class _PeeksAtOutcomes(_Good):
    def score(self, table):
        return table.frame["cost"].to_numpy()


@pytest.mark.parametrize(
    "cls, message",
    [
        (_NoSelf, "fit must return self"),
        (_BadAttribute, r"\['weights'\].*end in '_'"),
        (_MutatesInput, "fit modified the training table"),
        (_AltersParam, "clone"),
        (_GlobalRandom, "not deterministic"),
        (_OutOfRange, "is not a position"),
        (_BadGrid, "'beta', which is not a constructor parameter"),
        (_WrongScoreShape, "score returned shape"),
        (_PeeksAtOutcomes, "score raised KeyError.*no outcome columns"),
    ],
)
def test_check_learner_catches(cls, message):
    np.random.seed(0)  # _GlobalRandom draws from the global stream: keep the test reproducible
    with pytest.raises(AssertionError, match=message):
        check_learner(cls)


def test_check_learner_accepts_a_minimal_correct_learner():
    assert check_learner(_Good) == ["vanilla"]
    assert check_learner(_Good, variant="vanilla", params={"alpha": 3.0}) == ["vanilla"]
