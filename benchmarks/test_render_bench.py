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
from harness.world.scene import Box, Cylinder, Scene


@pytest.fixture(scope="module")
def world():
    robot = load_robot("panda")
    scene = Scene(
        table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
        target=Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3)),
        obstacles=(Box(size=(0.06, 0.08, 0.25), position=(0.45, 0.3, 0.325)),
                   Cylinder(radius=0.04, height=0.3, position=(0.62, -0.2, 0.35)),
                   Box(size=(0.1, 0.05, 0.15), position=(0.3, -0.28, 0.275))),
    )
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
