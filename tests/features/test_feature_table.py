"""The feature table: straight lines, one row per goal, plugin validation, third-party columns."""

import numpy as np
import pandas as pd
import pytest
from tests.features.feature_world import BOTTLE, TABLE, hand_goal_set

from harness.api import Feature
from harness.errors import BadInputError
from harness.features import (
    build_feature_table,
    compute_situation_features,
    domain_adapt,
    plugin_columns,
    straight_lines,
)
from harness.world.goalset import build_goal_set
from harness.world.scene import Box
from harness.world.situations import Situation
from harness_plugins.features.minimal import MinimalFeatures

MINIMAL = MinimalFeatures.columns


class GraspHeight(Feature):
    """A third-party feature: height of the grasp frame above the table top at the goal."""

    columns = ("grasp_height_above_table",)

    def compute(self, context):
        top = context.scene.table.position[2] + context.scene.table.size[2] / 2
        return {"grasp_height_above_table": np.array(
            [context.robot.frame_pose(g.q)[1][2] - top for g in context.goal_set.goals])}


class Returns(Feature):
    """A plugin that returns whatever it is told to (to test the checks)."""

    def __init__(self, columns=("bad",), values=None):
        self.columns = columns
        self.values = values

    def compute(self, context):
        return self.values(len(context.goal_set.goals)) if callable(self.values) else self.values


def _situation(panda, split="train", index=0, obstacles=(), start_offset=0.0):
    return Situation(split=split, index=index, robot="panda", start=tuple(panda.nominal + start_offset),
                     table=TABLE, target=BOTTLE, obstacles=tuple(obstacles))


@pytest.fixture(scope="module")
def world(panda):
    situation = _situation(panda)
    scene = situation.scene()
    return situation, scene, build_goal_set(panda, scene, np.asarray(situation.start), n_yaw=16)


def test_straight_lines_run_from_the_start_to_each_goal():
    start = np.array([0.0, 1.0, -1.0])
    goals = np.array([[1.0, 1.0, 1.0], [0.0, 3.0, -1.0]])
    lines = straight_lines(start, goals, 5)
    assert lines.shape == (2, 5, 3)
    np.testing.assert_array_equal(lines[:, 0], [start, start])
    np.testing.assert_array_equal(lines[:, -1], goals)
    np.testing.assert_allclose(np.diff(lines, axis=1), np.repeat(((goals - start) / 4)[:, None], 4, axis=1))
    assert straight_lines(start, np.zeros((0, 3)), 5).shape == (0, 5, 3)
    with pytest.raises(BadInputError, match="at least 2 waypoints"):
        straight_lines(start, goals, 1)
    with pytest.raises(BadInputError, match="shape"):
        straight_lines(start, goals[:, :2], 5)


def test_one_row_per_kept_goal(panda, world):
    situation, scene, goal_set = world
    plugins = [("minimal", MinimalFeatures())]
    frame = compute_situation_features(situation, panda, scene, goal_set, plugins, 64)
    descriptor = np.asarray(situation.descriptor(), dtype=float)
    desc = [f"desc_{k}" for k in range(len(descriptor))]
    assert list(frame.columns) == ["situation_id", "split", "yaw_index", "yaw", *MINIMAL, *desc]
    assert len(frame) == len(goal_set.goals)
    assert (frame["situation_id"] == situation.situation_id).all() and (frame["split"] == "train").all()
    assert frame["yaw_index"].tolist() == [g.yaw_index for g in goal_set.goals]
    np.testing.assert_allclose(frame["yaw"], [g.yaw for g in goal_set.goals])
    np.testing.assert_allclose(frame[desc].to_numpy(), np.tile(descriptor, (len(frame), 1)))
    np.testing.assert_allclose(frame["start_goal_distance"],
                               [np.linalg.norm(g.q - np.asarray(situation.start)) for g in goal_set.goals])


def test_a_third_party_plugin_adds_a_column(panda, world):
    situation, scene, goal_set = world
    plugins = [("minimal", MinimalFeatures()), ("grasp_height", GraspHeight())]
    frame = compute_situation_features(situation, panda, scene, goal_set, plugins, 32)
    assert list(frame.columns[4:11]) == [*MINIMAL, "grasp_height_above_table"]
    # every goal grasps the bottle at its centre, 0.1 m above the 0.2 m table top
    np.testing.assert_allclose(frame["grasp_height_above_table"], 0.1, atol=1e-5)
    # and a suite can hand it to the learners
    _, learner = domain_adapt(frame, ["goal_radius", "grasp_height_above_table"], "train")
    assert learner == ["goal_radius", "grasp_height_above_table"]


def test_nan_names_the_plugin_the_column_and_the_situation(panda, world):
    situation, scene, goal_set = world

    def one_nan(n):
        v = np.ones(n)
        v[2] = np.nan
        return {"clutter_score": v}

    plugins = [("minimal", MinimalFeatures()), ("scorer", Returns(("clutter_score",), one_nan))]
    with pytest.raises(BadInputError) as err:
        compute_situation_features(situation, panda, scene, goal_set, plugins, 16)
    msg = str(err.value)
    assert "'scorer'" in msg and "'clutter_score'" in msg and situation.situation_id in msg
    assert f"yaw_index {goal_set.goals[2].yaw_index}" in msg


@pytest.mark.parametrize("values, message", [
    (lambda n: {}, "missing"),
    (lambda n: {"bad": np.ones(n + 1)}, "one value per goal"),
    (lambda n: {"bad": np.full(n, np.inf)}, "non-finite"),
    (lambda n: {"bad": ["x"] * n}, "not numbers"),
    (lambda n: {"bad": np.ones(n), "extra": np.ones(n)}, "does not declare.*extra"),
    (lambda n: [1.0] * n, "dict"),
])
def test_malformed_plugin_output_is_an_error(panda, world, values, message):
    situation, scene, goal_set = world
    with pytest.raises(BadInputError, match=message) as err:
        compute_situation_features(situation, panda, scene, goal_set, [("odd", Returns(values=values))], 16)
    assert "'odd'" in str(err.value) and situation.situation_id in str(err.value)


def test_column_names_are_checked_before_anything_runs():
    with pytest.raises(BadInputError, match="declared by both feature plugin 'a' and 'b'"):
        plugin_columns([("a", Returns(("x",))), ("b", Returns(("x",)))])
    for reserved in ("cost", "yaw", "desc_3", "raw_x", "situation_mean_y"):
        with pytest.raises(BadInputError, match="reserves"):
            plugin_columns([("a", Returns((reserved,)))])
    with pytest.raises(BadInputError, match="tuple of column names"):
        plugin_columns([("a", Returns("abc"))])


def test_an_exception_in_a_plugin_says_where(panda, world):
    situation, scene, goal_set = world

    class Crashes(Feature):
        columns = ("c",)

        def compute(self, context):
            raise ZeroDivisionError("boom")

    with pytest.raises(ZeroDivisionError) as err:
        compute_situation_features(situation, panda, scene, goal_set, [("crashy", Crashes())], 16)
    assert any("'crashy'" in note and situation.situation_id in note for note in err.value.__notes__)


def test_a_situation_without_goals_gives_no_rows(panda, world):
    situation, scene, goal_set = world
    empty = hand_goal_set(panda, scene, np.zeros((0, panda.n_dof)), yaw_index=[], n_yaw=16,
                          free=np.zeros(16, bool))
    frame = compute_situation_features(situation, panda, scene, empty, [("minimal", MinimalFeatures())], 16)
    assert len(frame) == 0 and set(MINIMAL) <= set(frame.columns)


def test_feature_table_of_several_situations_then_domain_adaptation(panda, world):
    situation, scene, goal_set = world
    other = _situation(panda, split="test", index=0, start_offset=0.2,
                       obstacles=(Box(size=(0.06, 0.06, 0.3), position=(0.45, 0.13, 0.35)),))
    other_scene = other.scene()
    other_goals = build_goal_set(panda, other_scene, np.asarray(other.start), n_yaw=16)
    table = build_feature_table([(situation, scene, goal_set), (other, other_scene, other_goals)], panda,
                                [("minimal", MinimalFeatures())], 64)
    assert len(table) == len(goal_set.goals) + len(other_goals.goals)
    assert table["situation_id"].unique().tolist() == ["train/0", "test/0"]
    assert pd.api.types.is_integer_dtype(table["yaw_index"])
    # the pipeline joins the run table on these two columns: they are a key
    assert not table.duplicated(["situation_id", "yaw_index"]).any()
    adapted, learner = domain_adapt(table, list(MINIMAL), "train")
    assert learner == [*MINIMAL, "situation_mean_start_goal_distance",
                       "situation_mean_straight_line_obstacle_cost"]
    assert np.isfinite(adapted[learner].to_numpy()).all()
    np.testing.assert_allclose(adapted["raw_start_goal_distance"], table["start_goal_distance"])


def test_empty_feature_table_has_the_columns(panda):
    table = build_feature_table([], panda, [("minimal", MinimalFeatures())], 64)
    assert len(table) == 0 and ["situation_id", "split", "yaw_index", "yaw", *MINIMAL] == list(table.columns)
