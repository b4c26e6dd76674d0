"""The hull-distance stage of the self-collision culling (CollisionChecker._hull_cleared) clears
only segments on which the two hulls provably stay apart.

Since it also clears a run of segments by the distances at its two ends (d + d' above the run's
summed motion bound), every segment it clears is held here to python-fcl itself: the pair's hull
distance is positive at every row of the segment densified ten times finer than the check's
step. The trajectories are the kind the check sees (Goal Set CHOMP's final trajectories, whose
wrist hulls stay 2-4 cm apart) and random smooth ones.
"""

from __future__ import annotations

import fcl
import numpy as np
import pytest
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp

from harness.api import Problem
from harness.world.collision import CollisionChecker, densify
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

SCENE = Scene(table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
              target=Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3)),
              obstacles=(Box(size=(0.06, 0.08, 0.25), position=(0.45, 0.3, 0.325)),
                         Cylinder(radius=0.04, height=0.3, position=(0.62, -0.2, 0.35))))


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


def _trajectories(robot) -> list[np.ndarray]:
    goal_set = build_goal_set(robot, SCENE, robot.nominal, n_yaw=8)
    out = [GoalSetChomp().solve(Problem(robot, SCENE, robot.nominal, g.q, goal_set.region)).trajectory
           for g in goal_set.goals]
    rng = np.random.default_rng(3)
    for _ in range(30):
        start = robot.clip(robot.nominal + rng.uniform(-0.6, 0.6, robot.n_dof))
        goal = robot.clip(start + rng.uniform(-1.5, 1.5, robot.n_dof))
        tau = np.linspace(0, 1, 32)[:, None]
        traj = start + tau * (goal - start) + np.sin(np.pi * tau) * rng.normal(0, 0.3, robot.n_dof)
        out.append(np.clip(traj, robot.lower, robot.upper))
    return out


def _apart_along(checker, n, a, b, step) -> bool:
    """Whether link pair ``n``'s hulls keep a positive distance at every row of [a, b] densified to ``step``."""
    g = checker.geometry
    i, j = checker._pairs[n]
    R, P, _ = g.frames(densify(np.stack([a, b]), step))
    req = fcl.DistanceRequest()
    for t in range(len(R)):
        g.objects[i].setTransform(fcl.Transform(R[t, i], P[t, i]))
        g.objects[j].setTransform(fcl.Transform(R[t, j], P[t, j]))
        if fcl.distance(g.objects[i], g.objects[j], req, fcl.DistanceResult()) <= 0.0:
            return False
    return True


def test_every_segment_the_hull_stage_clears_keeps_the_hulls_apart(robot):
    checker = CollisionChecker(robot, SCENE)
    asked, cleared, runs = 0, 0, 0
    original = checker._hull_cleared

    def audited(n, R, P, todo, moves):
        nonlocal asked, cleared, runs
        out = original(n, R, P, todo, moves)
        assert not (out & ~todo).any()
        asked += int(todo.sum())
        cleared += int(out.sum())
        for t in np.nonzero(out)[0]:
            assert _apart_along(checker, n, traj[t], traj[t + 1], 0.002), (n, t)
        # runs of three or more cleared segments: the two-ended rule is exercised
        edges = np.diff(np.concatenate(([0], out.astype(int), [0])))
        runs += int(np.sum(np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0] >= 3))
        return out

    checker._hull_cleared = audited
    for traj in _trajectories(robot):
        checker.trajectory_first_contact(traj, approach_fraction=0.2)
    assert asked > 100 and cleared > 0.5 * asked and runs > 10, (asked, cleared, runs)
