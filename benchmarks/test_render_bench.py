"""Speed of the offscreen pictures at the default 960 x 720 (measured here, never asserted in tests).

One cluttered situation: a bottle, three obstacles, 16 yaw samples. Three pictures: the robot at
its start; a method's choice (start, chosen and best goal, 4 ghosted waypoints: two render passes);
every goal coloured by cost (start + all kept goals).
Run with ``python -m pytest benchmarks/test_render_bench.py``.
"""

import numpy as np
import pytest

from harness.report.render import BEST_RGBA, CHOSEN_RGBA, cost_colours, render_scene
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot


@pytest.fixture(scope="module")
def world(cluttered_scene):
    robot = load_robot("panda")
    scene = cluttered_scene
    goal_set = build_goal_set(robot, scene, robot.nominal, n_yaw=16)
    assert len(goal_set.goals) >= 2
    return robot, scene, goal_set


def test_render_start(benchmark, world):
    robot, scene, _ = world
    rgb, _ = benchmark(render_scene, scene, robot, [(robot.nominal, None)])
    assert rgb.shape == (720, 960, 3)


def test_render_choice_with_ghosts(benchmark, world):
    robot, scene, gs = world
    chosen, best = gs.goals[0].q, gs.goals[1].q
    traj = np.linspace(robot.nominal, chosen, 64)
    configs = [(robot.nominal, None), (best, BEST_RGBA), (chosen, CHOSEN_RGBA)]
    rgb, _ = benchmark(render_scene, scene, robot, configs, traj)
    assert rgb.shape == (720, 960, 3)


def test_render_every_goal(benchmark, world):
    robot, scene, gs = world
    colours = cost_colours(np.arange(len(gs.goals), dtype=float))
    configs = [(robot.nominal, None)] + [(g.q, c) for g, c in zip(gs.goals, colours)]
    rgb, _ = benchmark(render_scene, scene, robot, configs)
    assert rgb.shape == (720, 960, 3)
