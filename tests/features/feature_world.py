"""Hand-built scenes, goal sets and feature contexts on the real Panda for the feature tests."""

import numpy as np

from harness.api import FeatureContext
from harness.features import straight_lines
from harness.world.goalset import Goal, GoalSet, grasp_region_for
from harness.world.scene import Box, Cylinder

TABLE = Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1))
# a bottle every yaw but one can grasp from the nominal start (checked in test_minimal)
BOTTLE = Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3))
# far below the robot: a scene whose only nearby primitive is the target
FAR_TABLE = Box(size=(0.4, 0.4, 0.2), position=(0.0, 0.0, -5.0))


def hand_goal_set(robot, scene, configurations, yaw_index=None, n_yaw=None, free=None) -> GoalSet:
    """A real GoalSet holding the given configurations as goals (yaw index i by default)."""
    configurations = np.atleast_2d(np.asarray(configurations, dtype=float))
    yaw_index = list(range(len(configurations))) if yaw_index is None else list(yaw_index)
    n_yaw = n_yaw or max(yaw_index) + 1
    goals = [Goal(int(k), 2 * np.pi * k / n_yaw, q) for k, q in zip(yaw_index, configurations)]
    if free is None:
        free = np.zeros(n_yaw, bool)
        free[yaw_index] = True
    return GoalSet(region=grasp_region_for(scene, 0.0, robot), n_yaw=n_yaw, goals=goals,
                   free=np.asarray(free, bool), dropped={})


def make_context(robot, scene, goal_set, start=None, n_waypoints=64, situation=None) -> FeatureContext:
    start = robot.nominal if start is None else np.asarray(start, dtype=float)
    lines = straight_lines(start, goal_set.configurations().reshape(-1, robot.n_dof), n_waypoints)
    return FeatureContext(situation=situation, robot=robot, scene=scene, goal_set=goal_set,
                          straight_lines=lines)
