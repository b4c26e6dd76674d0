"""Speed of the minimal features (DESIGN §8: measured here, never asserted in tests).

One cluttered situation: a bottle, three obstacles, 16 yaw samples (9 kept goals), 64 waypoints.
Run with ``python -m pytest benchmarks/test_features_bench.py``.
"""

import numpy as np
import pytest

from harness.api import FeatureContext
from harness.features import straight_lines
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene
from harness_plugins.features.minimal import MinimalFeatures


@pytest.fixture(scope="module")
def context():
    robot = load_robot("panda")
    scene = Scene(
        table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
        target=Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3)),
        obstacles=(Box(size=(0.06, 0.08, 0.25), position=(0.45, 0.3, 0.325)),
                   Cylinder(radius=0.04, height=0.3, position=(0.62, -0.2, 0.35)),
                   Box(size=(0.1, 0.05, 0.15), position=(0.3, -0.28, 0.275))),
    )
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
