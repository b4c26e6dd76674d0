"""Baselines behave as documented: oracle best, nearest neighbour's trajectory, heuristics' argmin."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from harness_plugins.learners.baselines import (
    CheapestStraightLine,
    NearestNeighbour,
    NearestNeighbourGoal,
    Oracle,
    RandomDraw,
    RandomGoal,
    ShortestDistance,
)

from harness.api import GoalTable
from harness.checks import synthetic_goal_table


def situations(table: GoalTable, outcomes: bool = False) -> list[GoalTable]:
    out = []
    for _, sub in table.groups():
        sub = GoalTable(sub.frame.reset_index(drop=True), sub.feature_columns, None)
        out.append(sub if outcomes else sub.without_outcomes())
    return out


@pytest.fixture(scope="module")
def tables():
    train = synthetic_goal_table(12, failed_rate=0.15, seed=3)
    test = synthetic_goal_table(10, failed_rate=0.15, seed=4, split="test")
    return train, test


def test_oracle_chooses_the_lowest_final_cost_and_never_a_failed_run(tables):
    train, test = tables
    oracle = Oracle().fit(train)
    assert Oracle.needs_outcomes
    for rows in situations(test, outcomes=True):
        cost = rows.cost
        row = oracle.choose(rows, np.random.default_rng(0)).row
        assert cost[row] == np.nanmin(cost)
        assert rows.frame["status"].iloc[row] == "converged"


def test_oracle_never_picks_a_colliding_run_that_ties_with_the_only_usable_goal():
    # a failed run's cleaned cost is its situation's worst usable cost: with one usable goal that
    # is a tie, and the colliding run comes first (fig9_main's test/40 of replication 2 had this)
    frame = pd.DataFrame({"situation_id": "s", "cost": [0.0293, 0.0292, 0.0400],
                          "status": ["collision", "converged", "error"],
                          "collision_free": [False, True, False], "x": [0.0, 1.0, 2.0]})
    table = GoalTable(frame, ("x",))
    assert Oracle().fit(table).choose(table, np.random.default_rng(0)).row == 1


def test_oracle_when_every_run_failed_still_chooses_a_row():
    frame = pd.DataFrame({"situation_id": "s", "cost": [np.nan, np.nan], "status": ["error", "timeout"], "x": [0.0, 1.0]})
    assert Oracle().fit(GoalTable(frame, ("x",))).choose(GoalTable(frame, ("x",)), np.random.default_rng(0)).row == 0


def test_shortest_distance_and_cheapest_straight_line_take_the_argmin_of_their_column(tables):
    train, test = tables
    for cls, column in ((ShortestDistance, "start_goal_distance"), (CheapestStraightLine, "straight_line_obstacle_cost")):
        method = cls().fit(train)
        for rows in situations(test):
            assert method.choose(rows, np.random.default_rng(0)).row == int(np.argmin(rows.frame[column]))


def test_heuristics_read_the_raw_column_when_domain_adaptation_kept_one():
    frame = pd.DataFrame({
        "situation_id": "s", "x": [0.0, 0.0, 0.0],
        # what a learner sees (adapted) and the raw value disagree on purpose
        "start_goal_distance": [0.1, 0.5, 0.9], "raw_start_goal_distance": [3.0, 1.0, 2.0],
    })
    table = GoalTable(frame, ("x",))
    assert ShortestDistance().fit(table).choose(table, np.random.default_rng(0)).row == 1


def test_heuristic_without_its_column_fails_at_fit_with_the_column_name():
    table = GoalTable(pd.DataFrame({"situation_id": ["s"], "x": [0.0]}), ("x",))
    with pytest.raises(ValueError, match="straight_line_obstacle_cost"):
        CheapestStraightLine().fit(table)


def test_random_draw_is_uniform_among_clear_goals_and_reproducible(tables):
    train, test = tables
    method = RandomDraw().fit(train)
    rows = next(r for r in situations(test) if 2 <= (r.frame["goal_obstacle_cost"] == 0).sum() < len(r.frame))
    free = set(np.flatnonzero(rows.frame["goal_obstacle_cost"].to_numpy() == 0))
    picks = [method.choose(rows, np.random.default_rng(k)).row for k in range(200)]
    assert set(picks) == free
    again = [method.choose(rows, np.random.default_rng(k)).row for k in range(200)]
    assert picks == again
    anything = RandomDraw(free_column=None).fit(train)
    assert {anything.choose(rows, np.random.default_rng(k)).row for k in range(300)} == set(range(len(rows.frame)))


def test_random_is_the_uniform_distribution_over_the_same_candidates(tables):
    train, test = tables
    rows = next(r for r in situations(test) if 2 <= (r.frame["goal_obstacle_cost"] == 0).sum() < len(r.frame))
    free = rows.frame["goal_obstacle_cost"].to_numpy() == 0
    choice = RandomGoal().fit(train).choose(rows, np.random.default_rng(0))
    assert choice.row is None and choice.init_trajectory is None
    np.testing.assert_allclose(choice.probabilities, free / free.sum())


def test_random_falls_back_to_all_goals_when_none_is_clear(tables):
    train, test = tables
    rows = situations(test)[0]
    frame = rows.frame.assign(goal_obstacle_cost=0.5, raw_goal_obstacle_cost=0.5)
    crowded = GoalTable(frame, rows.feature_columns)
    method = RandomDraw().fit(train)
    assert {method.choose(crowded, np.random.default_rng(k)).row for k in range(300)} == set(range(len(frame)))
    expected = RandomGoal().fit(train).choose(crowded, np.random.default_rng(0)).probabilities
    np.testing.assert_allclose(expected, np.full(len(frame), 1.0 / len(frame)))


def _train_with_known_neighbours():
    """Three training situations with far-apart descriptors; situation k's best goal is known."""
    rows = []
    for s, (desc, best_yaw) in enumerate([((0.0, 0.0), 3), ((10.0, 0.0), 15), ((0.0, 10.0), 7)]):
        for yaw_index in (1, 3, 7, 11, 15):
            rows.append({
                "situation_id": f"train/{s}", "split": "train", "yaw_index": yaw_index,
                "yaw": 2 * np.pi * yaw_index / 16, "desc_0": desc[0], "desc_1": desc[1], "x0": 0.0,
                "cost": 1.0 if yaw_index == best_yaw else 2.0 + yaw_index, "status": "converged",
                "run_key": f"run-{s}-{yaw_index}",
            })
    # situation 1's cheapest run failed: its NaN must not make it "best"
    rows.append({**rows[5], "yaw_index": 0, "yaw": 0.0, "cost": np.nan, "status": "diverged", "run_key": "run-1-0"})
    frame = pd.DataFrame(rows)
    trajectories = {key: np.full((4, 7), i, dtype=float) for i, key in enumerate(frame["run_key"])}
    return GoalTable(frame, ("x0",), lambda key: trajectories[key]), trajectories


def _test_rows(desc, yaw_indices):
    frame = pd.DataFrame({
        "situation_id": "test/0", "split": "test", "yaw_index": list(yaw_indices),
        "yaw": [2 * np.pi * k / 16 for k in yaw_indices], "desc_0": desc[0], "desc_1": desc[1], "x0": 0.0,
    })
    return GoalTable(frame, ("x0",))


def test_nearest_neighbour_returns_the_best_trajectory_of_the_closest_training_situation():
    train, trajectories = _train_with_known_neighbours()
    method = NearestNeighbour().fit(train)
    for desc, expected in (((9.0, 1.0), "run-1-15"), ((0.5, 8.0), "run-2-7"), ((0.2, -0.1), "run-0-3")):
        choice = method.choose(_test_rows(desc, [0, 4, 8]), np.random.default_rng(0))
        assert choice.row is None
        np.testing.assert_array_equal(choice.init_trajectory, trajectories[expected])
        assert expected in choice.note


def test_nearest_neighbour_without_trajectories_is_an_error():
    train, _ = _train_with_known_neighbours()
    with pytest.raises(ValueError, match="trajectory"):
        NearestNeighbour().fit(GoalTable(train.frame, train.feature_columns, None))


def test_nearest_neighbour_goal_reuses_the_best_yaw_or_the_circularly_closest_one():
    train, _ = _train_with_known_neighbours()
    method = NearestNeighbourGoal().fit(train)
    # neighbour = situation 1, best yaw_index 15
    assert method.choose(_test_rows((9.0, 0.0), [2, 15, 9]), np.random.default_rng(0)).row == 1
    # 15 is absent: 0 is one step away around the circle, 12 is three
    assert method.choose(_test_rows((9.0, 0.0), [12, 0, 5]), np.random.default_rng(0)).row == 1
    # neighbour = situation 2, best yaw_index 7
    assert method.choose(_test_rows((0.0, 11.0), [8, 2]), np.random.default_rng(0)).row == 0


def test_baselines_refuse_a_variant(tables):
    train, _ = tables
    for cls in (RandomGoal, RandomDraw, NearestNeighbourGoal, Oracle, ShortestDistance):
        assert cls.variants == (None,)
        with pytest.raises(ValueError, match="without variants"):
            cls(variant="vanilla").fit(train)
