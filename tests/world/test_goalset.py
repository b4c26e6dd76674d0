"""The side-grasp goal set: residual, its Jacobian, IK goals, drop reasons."""

import numpy as np
import pytest

from harness.errors import SceneError
from harness.world.collision import CollisionChecker
from harness.world.goalset import GraspRegion, build_goal_set, grasp_region_for, require_goals, yaw_samples
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

TABLE = Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1))


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


@pytest.fixture(scope="module")
def scene():
    return Scene(TABLE, Cylinder(0.03, 0.2, (0.5, -0.1, 0.3)),
                 (Box((0.06, 0.06, 0.25), (0.62, -0.1, 0.325)),))


@pytest.fixture(scope="module")
def goal_set(robot, scene):
    return build_goal_set(robot, scene, robot.nominal, n_yaw=16, grasp_height=0.02, seed=3)


def test_region_pose_satisfies_residual(robot):
    region = GraspRegion(center=np.array([0.5, 0.0, 0.3]), frame=robot.grasp_frame)
    for yaw in yaw_samples(8):
        for flip in (False, True):
            R, _ = region.pose(yaw, flip)
            assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
            assert R[2, 2] == pytest.approx(0.0, abs=1e-12) and R[2, 1] == pytest.approx(0.0, abs=1e-12)
            assert np.allclose(R[:, 2], [np.cos(yaw), np.sin(yaw), 0.0])


def test_residual_jacobian_finite_differences(robot):
    region = GraspRegion(center=np.array([0.5, 0.1, 0.3]), frame=robot.grasp_frame)
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        J = region.jacobian(robot, q)
        Jn = np.stack([(region.residual(robot, q + h * e) - region.residual(robot, q - h * e)) / (2 * h)
                       for e in np.eye(robot.n_dof)], axis=1)
        assert J.shape == (5, robot.n_dof)
        assert np.allclose(J, Jn, atol=1e-8)


def test_kept_goals_on_region_and_collision_free(robot, scene, goal_set):
    assert 0 < len(goal_set.goals) <= 16
    assert [g.yaw_index for g in goal_set.goals] == sorted(g.yaw_index for g in goal_set.goals)
    assert set(goal_set.dropped) | {g.yaw_index for g in goal_set.goals} == set(range(16))
    assert goal_set.free.sum() == len(goal_set.goals)
    checker = CollisionChecker(robot, scene)
    region = goal_set.region
    assert np.allclose(region.center, [0.5, -0.1, 0.32])
    for g in goal_set.goals:
        assert np.linalg.norm(region.residual(robot, g.q)) < 1e-4
        assert g.yaw == pytest.approx(2 * np.pi * g.yaw_index / 16)
        assert region.yaw_of(robot, g.q) == pytest.approx(g.yaw, abs=1e-4)
        assert np.all(g.q >= robot.lower) and np.all(g.q <= robot.upper)
        assert not checker.in_collision(g.q)
    for reason in goal_set.dropped.values():
        assert reason in {"unreachable", "self_collision", "collision:table", "collision:target"} or \
            reason.startswith("collision:obstacle_")


def test_obstacle_behind_bottle_drops_far_side(goal_set):
    # the box stands right behind the bottle (+x): approaching from there must be impossible
    assert 8 in goal_set.dropped


def test_deterministic(robot, scene, goal_set):
    again = build_goal_set(robot, scene, robot.nominal, n_yaw=16, grasp_height=0.02, seed=3)
    assert again.dropped == goal_set.dropped
    for a, b in zip(again.goals, goal_set.goals):
        assert np.array_equal(a.q, b.q)


def test_unreachable_target_has_no_goals(robot):
    far = Scene(Box((0.8, 1.2, 0.2), (1.75, 0.0, 0.1)), Cylinder(0.03, 0.2, (1.6, 0.0, 0.3)))
    gs = build_goal_set(robot, far, robot.nominal, n_yaw=4, ik_restarts=2)
    assert gs.goals == [] and set(gs.dropped.values()) == {"unreachable"}

    class Sit:
        split, index = "far_split", 7

    with pytest.raises(SceneError, match="far_split"):
        require_goals(gs, Sit())


def test_grasp_region_from_dict(robot, scene):
    d = {"target": {"position": [0.5, -0.1, 0.3], "orientation": [0, 0, 0, 1], "radius": 0.03, "height": 0.2}}
    assert np.allclose(grasp_region_for(d, 0.05, robot).center, grasp_region_for(scene, 0.05, robot).center)
