"""Evaluation protocol: metric math, validation search, failures, determinism (issues 7.2 and 8.1).

All inputs are hand-made GoalTables with known answers; the learners are tiny fakes.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from harness.api import Choice, GoalTable, Learner
from harness.evaluation import (
    EXPECTATION,
    MethodRun,
    bootstrap_ci,
    evaluate_experiment,
    evaluate_method,
    loss_over_min_pct,
    summarize,
)


def make_table(costs: dict[str, list[float]], statuses: dict[str, list[str]] | None = None,
               split: str = "test") -> GoalTable:
    """One row per (situation, goal); feature ``f0`` equals the cost (a perfect feature)."""
    rows = []
    for sid, cs in costs.items():
        st = (statuses or {}).get(sid, ["converged"] * len(cs))
        for k, (c, s) in enumerate(zip(cs, st)):
            rows.append({"situation_id": sid, "split": split, "yaw_index": k, "yaw": 2 * np.pi * k / len(cs),
                         "f0": c, "desc_0": float(len(rows)), "cost": c, "status": s,
                         "collision_free": s == "converged", "run_key": f"{sid}#{k}", "wall_s": 0.01})
    return GoalTable(pd.DataFrame(rows), ("f0",))


class PickRow(Learner):
    """Always picks the row at position ``k`` (modulo the rows offered)."""

    variants = (None,)

    def __init__(self, variant=None, k=0):
        self.variant = variant
        self.k = k

    def fit(self, table):
        self.n_fit_rows_ = len(table.frame)
        return self

    def choose(self, rows, rng):
        assert "cost" not in rows.frame.columns, "outcomes must be hidden from a learner"
        return Choice(row=self.k % len(rows.frame))


class Oracle(PickRow):
    needs_outcomes = True

    def choose(self, rows, rng):
        return Choice(row=int(np.argmin(rows.frame["cost"].to_numpy())))


class RandomPick(PickRow):
    """A seeded random yaw (drawn in yaw order, so the row order does not matter)."""

    def choose(self, rows, rng):
        order = np.argsort(rows.frame["yaw_index"].to_numpy(), kind="stable")
        return Choice(row=int(order[rng.integers(len(order))]))


class Regressor(PickRow):
    """Predicts cost = f0 + offset; chooses the argmin (the default Learner.choose)."""

    predicts_cost = True

    def __init__(self, variant=None, offset=0.0):
        self.variant = variant
        self.offset = offset

    def score(self, table):
        return table.frame["f0"].to_numpy() + self.offset

    def choose(self, rows, rng):
        return Learner.choose(self, rows, rng)


class FromTrajectory(PickRow):
    def choose(self, rows, rng):
        return Choice(init_trajectory=np.zeros((4, 7)), note="reused a training trajectory")


# ------------------------------------------------------------------------------------------------
def test_loss_over_min_on_hand_made_numbers():
    assert loss_over_min_pct(12.0, 10.0) == pytest.approx(20.0)
    assert loss_over_min_pct(10.0, 10.0) == 0.0
    assert loss_over_min_pct(9.0, 10.0) == pytest.approx(-10.0)  # a trajectory init may beat the min
    assert loss_over_min_pct(3.0, 2.0) == pytest.approx(50.0)
    for bad_min in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError):
            loss_over_min_pct(1.0, bad_min)
    with pytest.raises(ValueError):
        loss_over_min_pct(np.nan, 1.0)


def test_choices_and_summary_on_hand_made_numbers():
    test = make_table({"test/0": [10.0, 12.0, 15.0], "test/1": [4.0, 2.0, 3.0], "test/2": [5.0, 5.5, 6.0]})
    res = evaluate_method(PickRow, "pick", None, {"k": 0}, {}, test, None, test, None, seed=0)
    ch = res.choices.set_index("situation_id")
    assert ch.loc["test/0", "loss_over_min_pct"] == pytest.approx(0.0)
    assert ch.loc["test/1", "loss_over_min_pct"] == pytest.approx(100.0)
    assert ch.loc["test/2", "loss_over_min_pct"] == pytest.approx(0.0)
    assert ch["min_cost"].tolist() == [10.0, 2.0, 5.0]
    assert ch["chosen_yaw_index"].tolist() == [0, 0, 0]
    s = summarize(res.choices, n_boot=200, seed=1)
    assert s["loss_over_min_pct"]["mean"] == pytest.approx(100.0 / 3)
    assert s["loss_over_min_pct"]["median"] == pytest.approx(0.0)
    assert s["best_goal_rate"] == pytest.approx(2 / 3)
    assert s["collision_free_rate"] == 1.0
    assert s["n_test_situations"] == 3 and s["failed_choices"] == 0 and s["excluded_situations"] == 0
    assert res.hyperparameters == {"k": 0} and res.validation_curve == []


def test_bootstrap_interval_is_seeded_and_contains_the_mean():
    values = np.random.default_rng(5).gamma(2.0, 4.0, size=60)
    a = bootstrap_ci(values, 1000, seed=3)
    b = bootstrap_ci(values, 1000, seed=3)
    c = bootstrap_ci(values, 1000, seed=4)
    assert a == b and a != c
    assert a[0] < values.mean() < a[1]
    assert bootstrap_ci(values, 0, seed=3) is None and bootstrap_ci(np.array([]), 100, seed=3) is None
    # chunked resampling gives the same interval whatever the chunk boundaries
    big = bootstrap_ci(np.arange(5000.0), 500, seed=0)
    assert big[0] < 2499.5 < big[1]


def test_validation_search_picks_the_grid_value_minimising_validation_loss():
    train = make_table({"train/0": [1.0, 2.0, 3.0, 4.0]}, split="train")
    # validation: k=2 is the best goal in both situations; losses k=0: 25/50, k=1: 50/100 ...
    validation = make_table({"validation/0": [10.0, 12.0, 8.0, 20.0],
                             "validation/1": [6.0, 8.0, 4.0, 5.0]}, split="validation")
    test = make_table({"test/0": [3.0, 2.0, 1.0, 9.0]})
    res = evaluate_method(PickRow, "pick", "data_efficient", {}, {"k": [0, 1, 2, 3]},
                          train, validation, test, None, seed=0)
    assert res.hyperparameters == {"k": 2}
    curve = {e["params"]["k"]: e["loss_over_min_pct"] for e in res.validation_curve}
    assert curve == pytest.approx({0: (25.0 + 50.0) / 2, 1: (50.0 + 100.0) / 2, 2: 0.0, 3: (150.0 + 25.0) / 2})
    assert [e["params"] for e in res.validation_curve] == [{"k": k} for k in range(4)]
    # refitted on train, then tested with the chosen value
    assert res.choices["chosen_yaw_index"].tolist() == [2]
    assert res.choices["best"].tolist() == [True]


def test_validation_search_ties_keep_the_first_combination_and_fixed_params_pass_through():
    validation = make_table({"validation/0": [5.0, 5.0, 9.0]}, split="validation")
    calls = []

    def factory(variant=None, **kw):
        calls.append(kw)
        return Regressor(variant=variant, **kw)

    res = evaluate_method(factory, "reg", "vanilla", {}, {"offset": [1.0, 0.0, -1.0]},
                          validation, validation, validation, None, seed=0)
    assert res.hyperparameters == {"offset": 1.0}  # all three tie at 0 %; the first wins
    assert calls == [{"offset": 1.0}, {"offset": 0.0}, {"offset": -1.0}, {"offset": 1.0}]
    with pytest.raises(ValueError, match="both fixed"):
        evaluate_method(factory, "reg", None, {"offset": 0.0}, {"offset": [1.0]},
                        validation, validation, validation, None, seed=0)


def test_failed_choices_are_counted_and_scored_as_the_worst_goal():
    test = make_table(
        {"test/0": [20.0, 10.0, 15.0], "test/1": [10.0, 12.0], "test/2": [7.0, 8.0]},
        statuses={"test/0": ["diverged", "converged", "converged"],
                  "test/2": ["error", "crashed"]},
    )
    res = evaluate_method(PickRow, "pick", None, {"k": 0}, {}, test, None, test, None, seed=0)
    ch = res.choices.set_index("situation_id")
    # test/0: the chosen run diverged -> scored as the worst successful goal (15 over 10 = 50 %)
    assert bool(ch.loc["test/0", "failed"]) and ch.loc["test/0", "status"] == "diverged"
    assert ch.loc["test/0", "loss_over_min_pct"] == pytest.approx(50.0)
    assert not ch.loc["test/0", "best"] and not ch.loc["test/0", "collision_free"]
    # test/2: every goal failed -> kept in the table, excluded from the metric, counted
    assert bool(ch.loc["test/2", "excluded"]) and np.isnan(ch.loc["test/2", "loss_over_min_pct"])
    assert "every goal" in ch.loc["test/2", "note"]
    s = summarize(res.choices, n_boot=100, seed=0)
    assert s["failed_choices"] == 1 and s["excluded_situations"] == 1 and s["n_test_situations"] == 2
    assert s["loss_over_min_pct"]["mean"] == pytest.approx((50.0 + 0.0) / 2)  # never silently dropped
    assert len(res.choices) == 3


def test_oracle_sees_outcomes_and_scores_zero():
    test = make_table({"test/0": [3.0, 1.0, 2.0], "test/1": [5.0, 6.0, 4.0]})
    res = evaluate_method(Oracle, "oracle", None, {}, {}, test, None, test, None, seed=0)
    s = summarize(res.choices, n_boot=50, seed=0)
    assert s["loss_over_min_pct"]["mean"] == 0.0 and s["best_goal_rate"] == 1.0


def test_trajectory_choices_go_through_the_runner_and_may_beat_the_minimum():
    test = make_table({"test/0": [10.0, 12.0], "test/1": [4.0, 5.0]})
    seen = []

    def runner(sid, init):
        seen.append((sid, init.shape))
        if sid == "test/1":
            return {"cost": np.nan, "collision_free": False, "status": "crashed", "run_key": "r1"}
        return {"cost": 9.0, "collision_free": True, "status": "converged", "run_key": "r0", "wall_s": 0.5}

    res = evaluate_method(FromTrajectory, "nn", None, {}, {}, test, None, test, runner, seed=0)
    ch = res.choices.set_index("situation_id")
    assert seen == [("test/0", (4, 7)), ("test/1", (4, 7))]
    assert ch.loc["test/0", "loss_over_min_pct"] == pytest.approx(-10.0)  # reported honestly
    assert ch.loc["test/0", "chosen_yaw_index"] == -1 and bool(ch.loc["test/0", "best"])
    assert ch.loc["test/0", "run_key"] == "r0" and ch.loc["test/0", "run_wall_s"] == 0.5
    assert bool(ch.loc["test/1", "failed"]) and ch.loc["test/1", "loss_over_min_pct"] == pytest.approx(25.0)
    with pytest.raises(ValueError, match="runner"):
        evaluate_method(FromTrajectory, "nn", None, {}, {}, test, None, test, None, seed=0)


def test_choices_are_deterministic_and_independent_of_situation_order():
    costs = {f"test/{i}": list(np.linspace(1.0, 2.0, 8) + i) for i in range(12)}
    test = make_table(costs)
    a = evaluate_method(RandomPick, "random", None, {}, {}, test, None, test, None, seed=7).choices
    b = evaluate_method(RandomPick, "random", None, {}, {}, test, None, test, None, seed=7).choices
    shuffled = GoalTable(test.frame.iloc[::-1].reset_index(drop=True), test.feature_columns)
    c = evaluate_method(RandomPick, "random", None, {}, {}, shuffled, None, shuffled, None, seed=7).choices
    d = evaluate_method(RandomPick, "random", None, {}, {}, test, None, test, None, seed=8).choices
    pick = lambda df: df.set_index("situation_id")["chosen_cost"].sort_index()  # noqa: E731
    pd.testing.assert_series_equal(pick(a), pick(b))
    pd.testing.assert_series_equal(pick(a), pick(c))  # one rng per situation id, not per position
    assert (pick(a) != pick(d)).any()


def test_predictions_and_goal_count_curve():
    train = make_table({"train/0": [1.0, 2.0]}, split="train")
    test = make_table({"test/0": [4.0, 3.0, 2.0, 1.0, 5.0], "test/1": [2.0, 9.0, 9.0, 9.0, 1.0]})
    exp = type("Exp", (), {"name": "main", "similarity": None, "goal_counts": [1, 2, 5]})()
    result = evaluate_experiment(
        exp, [(Regressor, MethodRun("linear_regression", "vanilla")), (PickRow, ("first", None, {}, {}))],
        train, None, test, None, seed=0)
    reg = result.methods[0]
    assert reg.predictions is not None and len(reg.predictions) == 10
    assert np.allclose(reg.predictions["predicted_cost"], reg.predictions["cost"])
    assert result.methods[1].predictions is None
    curve = result.goal_count_curve.set_index(["method", "n_goals"])
    # n=1 offers only the first yaw: both pick it, cost == true min
    assert curve.loc[("first", 1), "predicted_min_cost"] == curve.loc[("first", 1), "true_min_cost"] == 3.0
    # n=2 offers yaw 0 and 4: the perfect regressor picks the cheaper one
    assert curve.loc[("linear_regression", 2), "predicted_min_cost"] == pytest.approx((4.0 + 1.0) / 2)
    assert curve.loc[("first", 2), "predicted_min_cost"] == pytest.approx((4.0 + 2.0) / 2)
    assert curve.loc[("linear_regression", 5), "true_min_cost"] == pytest.approx(1.0)
    assert set(curve.columns) >= {"predicted_min_cost", "true_min_cost", "variant", "n_situations"}


def test_collision_flags_survive_a_csv_round_trip():
    test = make_table({"test/0": [1.0, 2.0]})
    test.frame["collision_free"] = ["False", "True"]  # what pandas reads back from an object column
    res = evaluate_method(PickRow, "pick", None, {"k": 0}, {}, test, None, test, None, seed=0)
    assert not res.choices["collision_free"].iloc[0]


# ------------------------------------------------------------------------------------------------
# Issue 14 item 2: a collision is a failure
def _with_collisions(table: GoalTable, colliding: dict[str, list[int]]) -> GoalTable:
    """Mark the listed rows' runs as colliding (status ``collision``, not collision-free)."""
    frame = table.frame.copy()
    for sid, rows in colliding.items():
        hit = (frame["situation_id"] == sid) & frame["yaw_index"].isin(rows)
        frame.loc[hit, "status"] = "collision"
        frame.loc[hit, "collision_free"] = False
    return GoalTable(frame, table.feature_columns)


def test_u_min_ignores_colliding_runs():
    # the cheapest run of test/0 collides: U_min is the cheapest collision-free one (10), not 5
    test = _with_collisions(make_table({"test/0": [5.0, 10.0, 12.0]}), {"test/0": [0]})
    res = evaluate_method(PickRow, "pick", None, {"k": 1}, {}, test, None, test, None, seed=0)
    row = res.choices.iloc[0]
    assert row["min_cost"] == 10.0 and row["loss_over_min_pct"] == pytest.approx(0.0) and bool(row["best"])
    # a converged run whose final trajectory collides (old caches: no 'collision' status) counts the same
    frame = make_table({"test/0": [5.0, 10.0, 12.0]}).frame.assign(collision_free=[False, True, True])
    res = evaluate_method(PickRow, "pick", None, {"k": 1}, {}, GoalTable(frame, ("f0",)), None,
                          GoalTable(frame, ("f0",)), None, seed=0)
    assert res.choices.iloc[0]["min_cost"] == 10.0


def test_a_colliding_chosen_run_is_scored_as_the_worst_collision_free_goal():
    # costs 5 (collides), 10, 12, 30 (collides): the worst collision-free goal costs 12 -> 20 % over 10
    test = _with_collisions(make_table({"test/0": [5.0, 10.0, 12.0, 30.0]}), {"test/0": [0, 3]})
    for k in (0, 3):
        res = evaluate_method(PickRow, "pick", None, {"k": k}, {}, test, None, test, None, seed=0)
        row = res.choices.iloc[0]
        assert row["loss_over_min_pct"] == pytest.approx(20.0)
        assert bool(row["failed"]) and not bool(row["best"]) and not bool(row["collision_free"])
        assert "worst collision-free goal" in row["note"]
    # a trajectory run that comes back colliding (nearest neighbour) is scored the same way
    out = {"cost": 1.0, "collision_free": False, "status": "converged", "run_key": "nn"}
    res = evaluate_method(FromTrajectory, "nn", None, {}, {}, test, None, test, lambda sid, init: out, seed=0)
    row = res.choices.iloc[0]
    assert row["loss_over_min_pct"] == pytest.approx(20.0) and bool(row["failed"])
    assert summarize(res.choices, 0, 0)["collision_free_rate"] == 0.0


def test_a_situation_without_a_collision_free_run_is_excluded_and_counted():
    test = _with_collisions(make_table({"test/0": [5.0, 10.0], "test/1": [3.0, 4.0], "test/2": [7.0, 9.0]}),
                            {"test/1": [0, 1], "test/2": [0, 1]})
    exp = type("Exp", (), {"name": "main", "similarity": None})()
    result = evaluate_experiment(exp, [(PickRow, MethodRun("pick", None, {"k": 1}))], test, None, test, None, seed=0)
    ch = result.methods[0].choices.set_index("situation_id")
    assert result.excluded_no_collision_free == 2
    assert ch["excluded"].tolist() == [False, True, True]
    assert ch.loc["test/1", "note"].startswith("no collision-free run")
    s = summarize(result.methods[0].choices, 0, 0)
    assert s["n_test_situations"] == 1 and s["excluded_situations"] == 2
    assert s["loss_over_min_pct"]["mean"] == pytest.approx(100.0)


# ------------------------------------------------------------------------------------------------
# Issue 15 item 4: random as its expectation
class Uniform(PickRow):
    """Equal weight on every row offered (what the ``random`` baseline returns)."""

    def choose(self, rows, rng):
        n = len(rows.frame)
        return Choice(probabilities=np.full(n, 1.0 / n))


def test_an_expectation_choice_is_scored_by_its_exact_expected_loss():
    # test/0: losses 0, 20, 50 %  -> 70/3; test/1: 3 collides (worst collision-free 4 = 100 % over 2),
    # 2 is the minimum, 4 is 100 %  -> (100 + 0 + 100)/3
    test = _with_collisions(make_table({"test/0": [10.0, 12.0, 15.0], "test/1": [3.0, 2.0, 4.0]}),
                            {"test/1": [0]})
    res = evaluate_method(Uniform, "random", None, {}, {}, test, None, test, None, seed=0)
    ch = res.choices.set_index("situation_id")
    assert ch.loc["test/0", "loss_over_min_pct"] == pytest.approx(70.0 / 3)
    assert ch.loc["test/1", "loss_over_min_pct"] == pytest.approx(200.0 / 3)
    assert ch["chosen_yaw_index"].tolist() == [EXPECTATION, EXPECTATION]
    s = summarize(res.choices, 0, 0)
    assert s["loss_over_min_pct"]["mean"] == pytest.approx((70.0 / 3 + 200.0 / 3) / 2)
    # the rates are the exact probabilities: of the best goal (1/3 each), of a collision-free run (1, 2/3)
    assert s["best_goal_rate"] == pytest.approx(1 / 3)
    assert s["collision_free_rate"] == pytest.approx((1.0 + 2 / 3) / 2)
    # no draw: any seed gives the same numbers
    again = evaluate_method(Uniform, "random", None, {}, {}, test, None, test, None, seed=99)
    assert again.choices["loss_over_min_pct"].tolist() == res.choices["loss_over_min_pct"].tolist()
    with pytest.raises(ValueError, match="probabilities"):
        from harness.evaluation import score_choice

        score_choice("test/0", test.frame.iloc[:3], Choice(probabilities=np.array([0.5, 0.6, 0.0])), None)


def test_the_registered_random_baseline_equals_the_mean_over_its_candidates():
    from harness_plugins.learners.baselines import RandomDraw, RandomGoal

    test = make_table({"test/0": [10.0, 12.0, 15.0, 11.0], "test/1": [2.0, 3.0, 2.5, 4.0]})
    expected = evaluate_method(RandomGoal, "random", None, {"free_column": None}, {}, test, None, test, None, 0)
    exact = [np.mean([0, 20, 50, 10]), np.mean([0, 50, 25, 100])]
    assert expected.choices["loss_over_min_pct"].tolist() == pytest.approx(exact)
    drawn = evaluate_method(RandomDraw, "random_draw", None, {"free_column": None}, {}, test, None, test, None, 0)
    assert set(drawn.choices["chosen_yaw_index"]) <= {0, 1, 2, 3}


# ------------------------------------------------------------------------------------------------
# Issue 15 item 3: the regressors' threshold by the fit error on low- and medium-cost examples
class Truncating(Regressor):
    """Predicts min(f0, cap) + bias: a low cap under-predicts the medium costs, a bias misfits every row."""

    def __init__(self, variant=None, cap=np.inf, bias=0.0):
        self.variant = variant
        self.cap = cap
        self.bias = bias

    def score(self, table):
        return np.minimum(table.frame["f0"].to_numpy(dtype=float), self.cap) + self.bias

    @classmethod
    def validation_criterion(cls, variant):
        return "low_cost_fit_error"


def test_low_cost_fit_error_criterion_ignores_the_expensive_third_and_is_recorded():
    # 6 validation rows, costs 1..6: the low and medium examples are the cheapest two thirds (<= 13/3)
    validation = make_table({"val/0": [1.0, 2.0, 6.0], "val/1": [3.0, 4.0, 5.0]}, split="val")
    res = evaluate_method(Truncating, "trunc", None, {}, {"cap": [2.0, 4.5, np.inf], "bias": [0.0]},
                          validation, validation, validation, None, seed=0)
    by_cap = {e["params"]["cap"]: e for e in res.validation_curve}
    assert by_cap[2.0]["criterion_value"] == pytest.approx(np.sqrt((1 + 4) / 4))  # rows 3 and 4 under-predicted
    assert by_cap[4.5]["criterion_value"] == 0.0 and by_cap[np.inf]["criterion_value"] == 0.0
    assert all(e["criterion"] == "low_cost_fit_error" and e["n_rows"] == 4 for e in res.validation_curve)
    # the argmin choices are the same for every cap, so the loss criterion could not tell them apart;
    # the fit error does, and ties keep the first (4.5)
    assert res.hyperparameters["cap"] == 4.5
    res = evaluate_method(Truncating, "trunc", None, {"cap": np.inf}, {"bias": [0.5, 0.0, -1.0]},
                          validation, validation, validation, None, seed=0)
    assert res.hyperparameters["bias"] == 0.0


def test_low_cost_rows_are_each_situations_kept_rows_concatenated():
    """The low- and medium-cost validation rows, selected in one go, are exactly the rows of
    selecting each situation's and concatenating them (the plain reference), dtypes included."""
    from harness.evaluation import LOW_MEDIUM_QUANTILE, _LowCostRows, _prepare_validation
    from tests.helpers import goal_table

    table = goal_table("validation", 9, 4, fail_some=True)
    situations = _prepare_validation(table)
    got = _LowCostRows.of(situations, table)
    cut = float(np.quantile(np.concatenate([s.costs[s.ok] for s in situations]), LOW_MEDIUM_QUANTILE))
    frames = [s.frame[s.ok & (s.costs <= cut)] for s in situations if (s.ok & (s.costs <= cut)).any()]
    expected = GoalTable(pd.concat(frames, ignore_index=True), table.feature_columns, None,
                         table.extras).without_outcomes().frame
    assert 0 < len(got.rows.frame) < sum(len(s.frame) for s in situations)
    pd.testing.assert_frame_equal(got.rows.frame, expected)
    np.testing.assert_array_equal(got.cost, np.concatenate([s.costs[s.ok & (s.costs <= cut)] for s in situations]))
