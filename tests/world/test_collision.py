"""python-fcl checker: the broad phase never hides a contact the plain pairwise check finds."""

import numpy as np
import pytest

from harness.world.collision import CollisionChecker, _collide, densify
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene


@pytest.fixture(scope="module")
def checker():
    robot = load_robot("panda")
    scene = Scene(Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1)), Cylinder(0.03, 0.2, (0.5, -0.1, 0.3)),
                  (Box((0.06, 0.06, 0.25), (0.62, -0.1, 0.325)), Cylinder(0.05, 0.3, (0.4, 0.2, 0.35))))
    return CollisionChecker(robot, scene)


def brute_force(checker, q):
    g = checker.geometry
    R, P = g.poses(q)
    g.place(R[0], P[0], range(len(g.links)))
    scene = {checker.names[k] for k, o in enumerate(checker.scene_objects) if any(_collide(l, o) for l in g.objects)}
    selfc = {(g.links[i], g.links[j]) for i, j in checker._pairs if _collide(g.objects[i], g.objects[j])}
    return scene, selfc


def test_poses_match_pinocchio(checker):
    robot = checker.robot
    Q = np.random.default_rng(0).uniform(robot.lower, robot.upper, size=(10, robot.n_dof))
    R, P = checker.geometry.poses(Q)
    for t, q in enumerate(Q):
        ref = robot.link_poses(q)
        for l, link in enumerate(checker.geometry.links):
            assert np.allclose(R[t, l], ref[link][0], atol=1e-12) and np.allclose(P[t, l], ref[link][1], atol=1e-12)


def test_broad_phase_is_exact(checker):
    robot = checker.robot
    rng = np.random.default_rng(1)
    n_hit = 0
    for _ in range(300):
        q = rng.uniform(robot.lower, robot.upper)
        scene, selfc = brute_force(checker, q)
        assert set(checker.colliding_objects(q)) == scene
        assert set(checker.self_collisions(q)) == selfc
        assert checker.in_collision(q) == bool(scene or selfc)
        n_hit += bool(scene)
    assert 20 < n_hit < 280  # the sample exercises both outcomes


def test_table_contact_and_distance(checker):
    robot = checker.robot
    q_down = np.array([0.0, 1.2, 0.0, -0.6, 0.0, 1.8, 0.785])  # arm stretched down onto the table
    assert "table" in checker.colliding_objects(q_down)
    assert checker.min_distance(q_down) < 0.0
    assert not checker.in_collision(robot.nominal)
    assert checker.min_distance(robot.nominal) > 0.0


def test_trajectory_check(checker):
    robot = checker.robot
    q_down = np.array([0.0, 1.2, 0.0, -0.6, 0.0, 1.8, 0.785])
    traj = np.array([robot.nominal, q_down])
    dense = densify(traj, 0.02)
    assert np.abs(np.diff(dense, axis=0)).max() <= 0.02 + 1e-12
    assert np.array_equal(dense[0], traj[0]) and np.array_equal(dense[-1], traj[-1])
    assert not checker.trajectory_collision_free(traj)
    first = checker.first_collision(dense)
    assert first > 0 and checker.in_collision(dense[first]) and not checker.in_collision(dense[first - 1])
    assert checker.trajectory_collision_free(np.array([robot.nominal, robot.nominal + 0.05]))
