"""Allowed contact with the grasped target (harness/world/contact.py) in the python-fcl judge.

The hand and fingers may touch the bottle at the goal and during the final approach; the same
contact earlier in the trajectory, or any contact of another link, is a collision.
"""

import numpy as np
import pytest

from harness.world.collision import CollisionChecker, densify
from harness.world.collision_reference import ReferenceCollisionChecker
from harness.world.contact import in_approach, sphere_target_weights, target_weight
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

TABLE = Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1))


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


@pytest.fixture(scope="module")
def grasp(robot):
    """A goal configuration grasping a bottle at (0.45, 0.0) and its grasp pose."""
    scene = Scene(TABLE, Cylinder(0.03, 0.2, (0.45, 0.0, 0.3)))
    gs = build_goal_set(robot, scene, robot.nominal, n_yaw=8)
    q = gs.goals[0].q
    R, p = robot.frame_pose(q)
    return q, R, p


def _scene_with_target_at(point, radius=0.008, height=0.02):
    return Scene(TABLE, Cylinder(radius, height, tuple(float(v) for v in point)))


def test_weight_fades_over_the_approach_only():
    tau = np.array([0.0, 0.5, 0.8, 0.9, 1.0])
    assert np.allclose(target_weight(tau, 0.2), [1.0, 1.0, 1.0, 0.5, 0.0])
    assert in_approach(tau, 0.2).tolist() == [False, False, True, True, True]


def test_only_hand_and_fingers_are_allowed(robot):
    w = sphere_target_weights(robot, 11, 0.2)
    allowed = {robot.sphere_link[s] for s in np.nonzero(w[-1] == 0.0)[0]}
    assert allowed == {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    assert np.all(w[:8] == 1.0)          # before the approach every sphere pays in full


def test_finger_touching_the_target_at_the_goal_is_allowed(robot, grasp):
    q, R, p = grasp
    finger_point = p + R @ np.array([0.0, 0.053, -0.01])      # inside the left finger's pad
    checker = CollisionChecker(robot, _scene_with_target_at(finger_point))
    assert checker.colliding_objects(q) == ["target"]         # it really touches
    assert not checker.in_collision(q, allow_target_contact=True)
    assert checker.in_collision(q, allow_target_contact=False)


def test_forearm_touching_the_target_is_a_collision_even_at_the_goal(robot, grasp):
    q, _, _ = grasp
    forearm = robot.link_poses(q)["panda_link5"][1]
    checker = CollisionChecker(robot, _scene_with_target_at(forearm, radius=0.02, height=0.05))
    assert checker.in_collision(q, allow_target_contact=True)


def test_hand_sweeping_through_the_bottle_mid_trajectory_is_flagged(robot, grasp):
    q_goal, _, _ = grasp
    # a fat bottle the open hand cannot hold without touching it
    checker = CollisionChecker(robot, Scene(TABLE, Cylinder(0.05, 0.2, (0.45, 0.0, 0.3))))
    assert checker.colliding_objects(q_goal) == ["target"]
    away = robot.nominal
    through = np.vstack([np.linspace(away, q_goal, 8), np.linspace(q_goal, away, 8)[1:]])
    tau, what = checker.trajectory_first_contact(through, approach_fraction=0.2)
    assert tau is not None and tau < 0.8 and "target" in what
    assert not checker.trajectory_collision_free(through, approach_fraction=0.2)
    # the same contact at the end of the trajectory is the grasp
    into = np.linspace(away, q_goal, 8)
    first_touch = checker.first_collision(densify(into, 0.02))
    _, tau_dense = densify(into, 0.02, return_times=True)
    assert tau_dense[first_touch] >= 0.8, "the fixture's contact must start inside the approach"
    assert checker.trajectory_collision_free(into, approach_fraction=0.2)
    assert not checker.trajectory_collision_free(into, approach_fraction=None)


def test_densify_times_are_normalised():
    traj = np.array([[0.0], [0.1], [0.1], [0.4]])
    dense, tau = densify(traj, 0.05, return_times=True)
    assert len(dense) == len(tau) and tau[0] == 0.0 and tau[-1] == 1.0
    assert np.all(np.diff(tau) > 0)
    # original waypoint k sits at k / (T - 1)
    for k, row in enumerate(traj):
        assert np.any(np.isclose(tau, k / 3.0) & np.all(np.isclose(dense, row), axis=1))


def _full_check(checker, traj, approach_fraction, max_step=0.02):
    """The plain check: every densified row, no culling (``checker`` a ReferenceCollisionChecker,
    so that the compiled broad phase is not its own reference)."""
    dense, tau = densify(traj, max_step, return_times=True)
    allow = False if approach_fraction is None else in_approach(tau, approach_fraction)
    row = checker.first_collision(dense, True, True, allow)
    return None if row < 0 else float(tau[row])


@pytest.mark.parametrize("approach_fraction", [0.2, None])
def test_culled_check_gives_the_full_checks_verdict(robot, approach_fraction):
    """The sphere-bound culling of the final-trajectory check (compiled, harness/world/cull.py, and
    the hull-distance runs of CollisionChecker._hull_cleared) never changes its verdict or the
    first contact, on 150 random smooth trajectories through a cluttered scene (a mix of free and
    colliding ones, self-collisions among them), against every densified row through the numpy
    broad phase and python-fcl."""
    scene = Scene(TABLE, Cylinder(0.03, 0.2, (0.45, 0.0, 0.3)),
                  (Box((0.06, 0.08, 0.25), (0.47, 0.14, 0.325)), Cylinder(0.04, 0.3, (0.55, -0.15, 0.35))))
    checker = CollisionChecker(robot, scene)
    reference = ReferenceCollisionChecker(robot, scene)
    gs = build_goal_set(robot, scene, robot.nominal, n_yaw=8)
    rng = np.random.default_rng(7)
    verdicts, self_hits = [], 0
    for i in range(150):
        start = robot.clip(robot.nominal + rng.uniform(-0.4, 0.4, robot.n_dof))
        goal = gs.goals[i % len(gs.goals)].q if i % 2 else robot.clip(start + rng.uniform(-1.0, 1.0, robot.n_dof))
        tau = np.linspace(0, 1, 16)[:, None]
        traj = start + tau * (goal - start) + np.sin(np.pi * tau) * rng.normal(0, 0.3, robot.n_dof)
        traj = np.clip(traj, robot.lower, robot.upper)
        traj[-1] = goal
        expected = _full_check(reference, traj, approach_fraction)
        got, what = checker.trajectory_first_contact(traj, approach_fraction=approach_fraction)
        assert got == expected, f"trajectory {i}"
        assert (got is None) == (not what)
        verdicts.append(got is None)
        self_hits += any(w.startswith("self:") for w in what)
    assert 0.1 < np.mean(verdicts) < 0.9, "the sample must hold both free and colliding trajectories"
    assert self_hits > 0, "and self-collisions"
