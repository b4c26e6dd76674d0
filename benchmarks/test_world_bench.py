"""Speed of the world model (docs/design.md §8: measured here, never asserted in tests).

Goal-set construction for the Fig. 9 training split (16 yaws, the main suite builds ~230 of these),
the SDF at every sphere of a 64-waypoint trajectory, and the dense fcl check of a trajectory.
Run with ``python -m pytest benchmarks/test_world_bench.py``.
"""

import numpy as np
import pytest

from harness.suite import load_suite
from harness.world.collision import CollisionChecker
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.situations import sample_situations


@pytest.fixture(scope="module")
def world():
    robot = load_robot("panda")
    suite = load_suite("scenarios/fig9_main.yaml")
    situations = sample_situations("train", suite.splits["train"].model_copy(update={"count": 8}), robot)
    return robot, situations


def test_goal_set_16_yaws(benchmark, world):
    robot, situations = world
    it = iter(range(10**9))

    def build():
        s = situations[next(it) % len(situations)]
        return build_goal_set(robot, s.scene(), np.asarray(s.start), n_yaw=16, seed=int(s.key()[:8], 16))

    benchmark(build)


def test_sdf_all_spheres_64_waypoints(benchmark, world):
    robot, situations = world
    scene = situations[0].scene()
    Q = np.linspace(robot.nominal, robot.nominal + 0.5, 64)
    points = np.concatenate([robot.sphere_centers(q) for q in Q])
    benchmark(scene.signed_distance_and_gradient, points)


def test_trajectory_collision_check(benchmark, world):
    robot, situations = world
    s = situations[0]
    checker = CollisionChecker(robot, s.scene())
    goal = build_goal_set(robot, s.scene(), np.asarray(s.start), n_yaw=16).goals[0].q
    traj = np.linspace(np.asarray(s.start), goal, 64)
    benchmark(checker.trajectory_collision_free, traj)
