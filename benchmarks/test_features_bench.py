"""Speed of the minimal features (docs/design.md §8: measured here, never asserted in tests).

One cluttered situation: a bottle, three obstacles, 16 yaw samples (9 kept goals), 64 waypoints.
Run with ``python -m pytest benchmarks/test_features_bench.py``.
"""

import numpy as np
import pytest

from harness.api import FeatureContext
from harness.features import straight_lines
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness_plugins.features.minimal import MinimalFeatures


@pytest.fixture(scope="module")
def context(cluttered_scene):
    robot = load_robot("panda")
    scene = cluttered_scene
    goal_set = build_goal_set(robot, scene, robot.nominal, n_yaw=16)
    lines = straight_lines(robot.nominal, goal_set.configurations(), 64)
    return FeatureContext(situation=None, robot=robot, scene=scene, goal_set=goal_set, straight_lines=lines)


def test_minimal_features_one_situation(benchmark, context):
    features = MinimalFeatures()
    features.compute(context)  # compile (numba cache) outside the timing
    out = benchmark(features.compute, context)
    assert np.isfinite(out["straight_line_obstacle_cost"]).all()


def test_feature_rows_one_situation(benchmark, context):
    """The whole per-situation step of the pipeline: straight lines, plugin, checks, DataFrame."""
    from harness.features import compute_situation_features
    from harness.world.situations import Situation

    scene = context.scene
    situation = Situation("train", 0, "panda", tuple(context.robot.nominal), scene.table, scene.target,
                          scene.obstacles)
    plugins = [("minimal", MinimalFeatures())]
    frame = benchmark(compute_situation_features, situation, context.robot, scene, context.goal_set,
                      plugins, 64)
    assert len(frame) == len(context.goal_set.goals)
