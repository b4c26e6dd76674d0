"""Learners on synthetic tables whose answer is known (issue 7, "Must show")."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from harness_plugins.learners.baselines import RandomGoal
from harness_plugins.learners.gaussian_process import GaussianProcess
from harness_plugins.learners.ioc import IocLearner
from harness_plugins.learners.linear import LinearRegression
from harness_plugins.learners.neural_net import NeuralNet
from harness_plugins.learners.ranking import RankingLearner
from harness_plugins.learners.svm import SvmLearner

from tests.learners.helpers import evaluate

VARIANTS = ("vanilla", "data_efficient")


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("cls", [LinearRegression, IocLearner], ids=lambda c: c.__name__)
def test_linear_models_find_the_best_goal_of_a_linear_cost(cls, variant, linear_tables):
    train, test = linear_tables
    outcome = evaluate(cls(variant=variant).fit(train), test)
    assert outcome.best_rate >= 0.95, outcome


@pytest.fixture(scope="module")
def random_loss(linear_tables):
    train, test = linear_tables
    return evaluate(RandomGoal(free_column=None).fit(train), test).mean_loss_pct


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("cls", [SvmLearner, RankingLearner, GaussianProcess, NeuralNet], ids=lambda c: c.__name__)
def test_learners_beat_random_clearly_on_a_linear_cost(cls, variant, linear_tables, random_loss):
    train, test = linear_tables
    outcome = evaluate(cls(variant=variant).fit(train), test)
    assert random_loss > 15.0  # the task is not trivial: a random goal loses a lot
    assert outcome.mean_loss_pct < 0.4 * random_loss, (outcome, random_loss)


@pytest.mark.parametrize("cls", [LinearRegression, GaussianProcess, NeuralNet], ids=lambda c: c.__name__)
def test_truncating_costs_beats_fitting_huge_outliers(cls, outlier_tables):
    train, test = outlier_tables
    vanilla = evaluate(cls(variant="vanilla").fit(train), test)
    truncated = evaluate(cls(variant="data_efficient", truncate_quantile=0.8).fit(train), test)
    assert vanilla.mean_loss_pct > 10.0  # the outliers really do spoil the untruncated fit
    assert truncated.mean_loss_pct < 0.1 * vanilla.mean_loss_pct, (truncated, vanilla)
    assert truncated.best_rate > vanilla.best_rate + 0.5


def test_truncation_threshold_is_the_quantile_of_the_training_costs(outlier_tables):
    train, _ = outlier_tables
    lr = LinearRegression(variant="data_efficient", truncate_quantile=0.5).fit(train)
    assert lr.threshold_ == pytest.approx(np.nanmedian(train.cost))
    assert LinearRegression().fit(train).threshold_ == np.inf
    assert LinearRegression(variant="data_efficient", truncate_quantile=1.0).fit(train).threshold_ == np.nanmax(train.cost)


def test_regressors_score_is_their_predicted_cost(linear_tables):
    train, test = linear_tables
    for cls in (LinearRegression, GaussianProcess, NeuralNet):
        assert cls.predicts_cost is True
        predicted = cls().fit(train).score(test.without_outcomes())
        # The scene difficulty is not among the features, so compare within situations: the
        # prediction follows the true cost of each goal (Fig. 6 left).
        sid = test.frame["situation_id"]
        centred_pred = predicted - pd.Series(predicted, index=test.frame.index).groupby(sid).transform("mean")
        centred_cost = test.frame["cost"] - test.frame["cost"].groupby(sid).transform("mean")
        assert np.corrcoef(centred_pred, centred_cost)[0, 1] > 0.95, cls.__name__


def test_ioc_data_efficient_margin_is_the_nonnegative_cost_difference(linear_tables):
    train, _ = linear_tables
    ioc = IocLearner(variant="data_efficient").fit(train)
    # With the paper's printed sign (a margin <= 0) w = 0 already satisfies every constraint and
    # nothing is learned; with U(g) - U(g_exp) >= 0 the expert of every training situation is recovered.
    assert np.linalg.norm(ioc.coef_) > 0.1
    assert ioc.expert_rate_ >= 0.95
    assert ioc.cost_unit_ == pytest.approx(np.median([sub.cost.min() for _, sub in train.groups()]))


def test_ioc_vanilla_margin_depends_on_features_not_costs(linear_tables):
    train, _ = linear_tables
    scaled = type(train)(train.frame.assign(cost=train.frame["cost"] * 1000.0), train.feature_columns)
    a = IocLearner().fit(train).coef_
    b = IocLearner().fit(scaled).coef_
    np.testing.assert_allclose(a, b)  # only the identity of the best goal matters to vanilla MMP
    c = IocLearner(variant="data_efficient").fit(train).coef_
    d = IocLearner(variant="data_efficient").fit(scaled).coef_
    np.testing.assert_allclose(c, d, rtol=1e-9)  # the cost margin is in units of the median best cost


def test_svm_vanilla_labels_only_the_best_goal(linear_tables):
    train, _ = linear_tables
    n_situations = train.frame["situation_id"].nunique()
    assert SvmLearner().fit(train).n_positive_ == n_situations
    wider = SvmLearner(variant="data_efficient", within_pct=5).fit(train).n_positive_
    widest = SvmLearner(variant="data_efficient", within_pct=50).fit(train).n_positive_
    assert n_situations < wider < widest <= len(train.frame)


def test_svm_chooses_at_random_among_predicted_positives(linear_tables):
    train, test = linear_tables
    svm = SvmLearner(variant="data_efficient", within_pct=20).fit(train)
    sub = next(sub for _, sub in test.groups() if (svm.decision_function(sub) > 0).sum() >= 2)
    rows = sub.without_outcomes()
    positive = set(np.flatnonzero(svm.decision_function(rows) > 0))
    picks = {svm.choose(rows, np.random.default_rng(k)).row for k in range(60)}
    assert picks == positive


def test_svm_falls_back_to_all_goals_when_none_is_predicted_positive(linear_tables):
    train, test = linear_tables
    svm = SvmLearner().fit(train)
    _, sub = next(iter(test.groups()))
    rows = sub.without_outcomes()
    # Push every goal far to the "bad" side of the hyperplane.
    w = svm.svc_.coef_[0] / svm.scaler_.scale_
    shifted = rows.frame.copy()
    shifted[list(rows.feature_columns)] = rows.X - 100.0 * np.sign(w)
    far = type(rows)(shifted, rows.feature_columns)
    assert not (svm.decision_function(far) > 0).any()
    picks = {svm.choose(far, np.random.default_rng(k)).row for k in range(200)}
    assert picks == set(range(len(rows.frame)))


def test_ranking_data_efficient_down_weights_near_ties(linear_tables):
    train, test = linear_tables
    # Costs that differ by less than the cap get a weight below one; with a huge cap every pair
    # weighs ~0 relative to the largest gap, so the fit is still a valid ranker.
    for cap in RankingLearner.hyperparameter_grid("data_efficient")["gap_cap"]:
        outcome = evaluate(RankingLearner(variant="data_efficient", gap_cap=cap).fit(train), test)
        assert outcome.best_rate >= 0.9, (cap, outcome)


@pytest.mark.parametrize(
    "cls, knob",
    [(LinearRegression, {"truncate_quantile": 0.5}), (GaussianProcess, {"truncate_quantile": 0.5}),
     (NeuralNet, {"truncate_quantile": 0.5}), (SvmLearner, {"within_pct": 5}), (RankingLearner, {"gap_cap": 0.1})],
    ids=lambda x: getattr(x, "__name__", ""),
)
def test_vanilla_refuses_a_data_efficient_knob(cls, knob, linear_tables):
    train, _ = linear_tables
    with pytest.raises(ValueError, match="data_efficient"):
        cls(variant="vanilla", **knob).fit(train)


@pytest.mark.parametrize("cls", [LinearRegression, IocLearner, SvmLearner, RankingLearner], ids=lambda c: c.__name__)
def test_unknown_variant_is_an_error(cls, linear_tables):
    train, _ = linear_tables
    with pytest.raises(ValueError, match="unknown variant"):
        cls(variant="fancy").fit(train)


def test_failed_runs_count_as_the_worst_goal():
    # Among successful runs the cost rises with x0; runs fail where x1 is high. Dropping the failed
    # rows would leave x1 irrelevant; giving them their situation's worst cost teaches x1 is bad.
    from harness.checks import synthetic_goal_table

    table = synthetic_goal_table(40, n_features=2, weights=np.array([1.0, 0.0]), seed=5)
    frame = table.frame.copy()
    fail = (frame["x1"] > 0.8).to_numpy()
    frame.loc[fail, "cost"] = np.nan
    frame.loc[fail, "status"] = "diverged"
    with_failures = type(table)(frame, table.feature_columns)
    successes_only = type(table)(frame.loc[~fail], table.feature_columns)
    assert LinearRegression().fit(with_failures).coef_[1] > 0.3
    assert abs(LinearRegression().fit(successes_only).coef_[1]) < 0.1
    for cls in (IocLearner, RankingLearner):
        assert cls().fit(with_failures).coef_[1] > 0.1, cls.__name__


def test_clean_costs_imputes_the_situation_worst_and_skips_all_failed_situations():
    import pandas as pd
    from harness_plugins.learners._common import clean_costs

    from harness.api import GoalTable

    frame = pd.DataFrame({
        "situation_id": ["a", "a", "a", "b", "b", "c"],
        "cost": [5.0, np.nan, 7.0, np.nan, 1e300, 2.0],
        "status": ["converged", "diverged", "max_iterations", "error", "timeout", "converged"],
        "x": [0.0] * 6,
    }, index=[9, 3, 7, 1, 2, 0])
    cost, keep = clean_costs(GoalTable(frame, ("x",)))
    np.testing.assert_array_equal(keep, [True, True, True, False, False, True])
    np.testing.assert_array_equal(cost[keep], [5.0, 7.0, 7.0, 2.0])
