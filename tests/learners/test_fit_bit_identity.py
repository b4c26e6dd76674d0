"""The learners' cheaper fits and scores (issue 19) give bit for bit what the code of commit dc21e00 gave.

* The neural net's fit (one flat L-BFGS parameter, gradients filled in place, the final loss without a
  backward pass) against its frozen dc21e00 copy (tests/learners/frozen_neural_net.py): the same
  weights, loss and predictions, byte for byte, at grid points of both variants.
* The shortcuts: :meth:`GoalTable.matrix` (``table.X`` and the baselines' descriptor rows, column by
  column instead of ``frame.loc[:, columns].to_numpy(dtype=float)``) and _common's ``standardise``
  (for ``StandardScaler.transform``): the same bytes in the same layout, and every learner and
  baseline fits, scores and chooses byte-identically when they are swapped back for the library calls.

Both sides run in this process, so the comparison holds on any CPU.
"""

from __future__ import annotations

import numpy as np
import pytest
from harness_plugins.learners import (
    _common,
    baselines,
    gaussian_process,
    ioc,
    linear,
    neural_net,
    ranking,
    svm,
)

from harness.api import GoalTable
from harness.checks import synthetic_goal_table
from tests.learners.frozen_neural_net import FrozenNeuralNet


@pytest.fixture(scope="module")
def fig9_like():
    """A Fig. 9-sized training table (130 situations, 8 features) and a test split."""
    return (synthetic_goal_table(130, n_features=8, noise=0.05, seed=1),
            synthetic_goal_table(30, n_features=8, noise=0.05, seed=3, split="test"))


def _fitted_state(learner) -> dict:
    """Every fitted attribute that is a number or an array, as bytes (so -0.0 and NaN payloads count)."""
    state = {}
    for name, value in vars(learner).items():
        if not name.endswith("_") or name.startswith("_"):
            continue
        if isinstance(value, np.ndarray) and value.dtype == object:  # ids: their bytes are pointers
            state[name] = value.tolist()
        elif isinstance(value, np.ndarray):
            state[name] = (value.dtype.str, value.shape, value.tobytes())
        elif isinstance(value, (float, int, np.floating, np.integer)):
            state[name] = np.float64(value).tobytes()
    return state


def _scores(learner, test) -> list[bytes]:
    """Scores of every test situation as the pipeline asks for them (outcomes hidden), and of each
    situation's first goal alone (a one-row matrix, whose layout numpy's matmul may treat apart)."""
    method = getattr(learner, "decision_function", learner.score)
    subs = [sub.without_outcomes() for _, sub in test.groups()]
    ones = [GoalTable(sub.frame.iloc[:1], sub.feature_columns) for sub in subs]
    return [np.asarray(method(sub)).tobytes() for sub in subs + ones]


NEURAL_NET_POINTS = [
    {"variant": "vanilla", "hidden_size": 8, "weight_decay": 1e-3},
    {"variant": "vanilla", "hidden_size": 32, "weight_decay": 1e-1},
    {"variant": "data_efficient", "hidden_size": 16, "weight_decay": 1e-2, "truncate_quantile": 0.3},
    {"variant": "data_efficient", "hidden_size": 32, "weight_decay": 1e-3, "truncate_quantile": 0.9},
]


@pytest.mark.parametrize("tables", ["linear_tables", "outlier_tables", "fig9_like"])
@pytest.mark.parametrize("params", NEURAL_NET_POINTS, ids=lambda p: "-".join(map(str, p.values())))
def test_neural_net_fit_is_the_dc21e00_fit_bit_for_bit(tables, params, request):
    train, test = request.getfixturevalue(tables)
    new = neural_net.NeuralNet(**params, random_state=3).fit(train)
    old = FrozenNeuralNet(**params, random_state=3).fit(train)
    assert set(_fitted_state(new)) >= {"W1_", "b1_", "w2_", "b2_", "loss_", "y_mean_", "y_scale_", "threshold_"}
    assert _fitted_state(new) == _fitted_state(old)
    assert _scores(new, test) == _scores(old, test)


def _tables_to_check(linear_tables, outlier_tables):
    train, test = outlier_tables
    sub = next(iter(test.groups()))[1]
    return [linear_tables[0], train, test, sub, sub.without_outcomes(), train.without_outcomes()]


def _library_matrix(table: GoalTable, columns) -> np.ndarray:
    """What GoalTable.matrix replaced: pandas' column selection."""
    return table.frame.loc[:, list(columns)].to_numpy(dtype=float)


def test_table_X_is_pandas_selection_bit_for_bit_in_its_layout(linear_tables, outlier_tables):
    for table in _tables_to_check(linear_tables, outlier_tables):
        new, old = table.X, _library_matrix(table, table.feature_columns)
        assert (new.dtype, new.shape, new.strides) == (old.dtype, old.shape, old.strides)
        assert new.tobytes() == old.tobytes()


def _layout(a: np.ndarray) -> tuple:
    """The strides that matter: those of axes longer than 1 (numpy ignores the others)."""
    return tuple(stride if n > 1 else None for n, stride in zip(a.shape, a.strides))


def test_matrix_handles_no_columns_and_one_row(outlier_tables):
    table = outlier_tables[1]
    one_goal = next(iter(table.groups()))[1].frame.iloc[:1].reset_index(drop=True)  # as the pipeline slices
    for frame in (table.frame, one_goal):
        for columns in ([], ["desc_0"], table.descriptor_columns):
            table_of = GoalTable(frame, tuple(table.feature_columns))
            new, old = table_of.matrix(columns), frame.loc[:, columns].to_numpy(dtype=float)
            assert (new.shape, new.tobytes()) == (old.shape, old.tobytes())
            if len(frame) > 1:  # one row: pandas may hand a strided view of its block; see _scores
                assert new.size == 0 or _layout(new) == _layout(old)


def test_standardise_is_the_scalers_transform_bit_for_bit(linear_tables, outlier_tables):
    scaler = _common.fit_scaler(linear_tables[0].X)
    for table in _tables_to_check(linear_tables, outlier_tables):
        X = table.X
        new, old = _common.standardise(scaler, X), scaler.transform(X)
        assert (new.dtype, new.shape, new.strides) == (old.dtype, old.shape, old.strides)
        assert new.tobytes() == old.tobytes()


LEARNERS = [
    (svm, "SvmLearner", [{"variant": "vanilla", "C": 0.1}, {"variant": "data_efficient", "within_pct": 5, "C": 1.0}]),
    (ioc, "IocLearner", [{"variant": "vanilla"}, {"variant": "data_efficient"}]),
    (ranking, "RankingLearner", [{"variant": "vanilla"}, {"variant": "data_efficient", "gap_cap": 0.03}]),
    (linear, "LinearRegression", [{"variant": "vanilla"}, {"variant": "data_efficient", "truncate_quantile": 0.5}]),
    (gaussian_process, "GaussianProcess", [{"variant": "vanilla"}, {"variant": "data_efficient", "truncate_quantile": 0.5}]),
    (neural_net, "NeuralNet", [{"variant": "vanilla", "hidden_size": 8}]),
]


@pytest.mark.parametrize(("module", "name", "points"), LEARNERS, ids=[name for _, name, _ in LEARNERS])
def test_learners_fit_and_score_the_same_with_the_library_calls(module, name, points, outlier_tables, monkeypatch):
    train, test = outlier_tables
    cls = getattr(module, name)
    fast = [(_fitted_state(learner := cls(**p).fit(train)), _scores(learner, test)) for p in points]
    monkeypatch.setattr(GoalTable, "matrix", _library_matrix)
    if hasattr(module, "standardise"):
        monkeypatch.setattr(module, "standardise", lambda scaler, X: scaler.transform(X))
    library = [(_fitted_state(learner := cls(**p).fit(train)), _scores(learner, test)) for p in points]
    assert fast == library


@pytest.mark.parametrize("name", ["NearestNeighbour", "NearestNeighbourGoal", "Oracle"])
def test_baselines_choose_the_same_with_the_library_calls(name, outlier_tables, monkeypatch):
    train, test = outlier_tables
    cls = getattr(baselines, name)

    def run():
        learner = cls().fit(train)
        choices = []
        for _, sub in test.groups():
            rows = sub if learner.needs_outcomes else sub.without_outcomes()
            choice = learner.choose(rows, np.random.default_rng(0))
            init = None if choice.init_trajectory is None else choice.init_trajectory.tobytes()
            score = None if name == "NearestNeighbour" else learner.score(rows).tobytes()
            choices.append((choice.row, choice.note, init, score))
        return _fitted_state(learner), choices

    fast = run()
    monkeypatch.setattr(GoalTable, "matrix", _library_matrix)
    assert fast == run()
