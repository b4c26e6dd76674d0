"""CHOMP and Goal Set CHOMP on real scenes, and the paper's Fig. 1 toy (issue 4, item 5)."""

import numpy as np
import pytest
from harness_plugins.optimizers import chomp as chomp_module
from harness_plugins.optimizers import goalset_chomp as goalset_module
from harness_plugins.optimizers.chomp import Chomp
from harness_plugins.optimizers.covariant import chomp_step, covariant_descent
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp
from harness_plugins.optimizers.point_robot import PointRobotField
from harness_plugins.optimizers.trajectory import smoothness_metric, straight_line, via_point
from sklearn.base import clone

from harness.api import Optimizer, OptimizerResult, Problem
from harness.world.collision import CollisionChecker
from harness.world.goalset import build_goal_set
from harness.world.scene import Box, Cylinder, Scene

TABLE = Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1))


# ------------------------------------------------------------------------------ fixed goal
def test_a_straight_line_through_a_box_is_bent_out_of_collision(panda):
    start = np.array([-1.0, 0.3, 0.0, -1.8, 0.0, 2.1, 0.785])
    goal = np.array([1.0, 0.3, 0.0, -1.8, 0.0, 2.1, 0.785])
    _, hand = panda.frame_pose(straight_line(start, goal, 64)[32])
    # a post where the hand passes half way; the table and the bottle out of the way
    scene = Scene(Box((0.8, 1.2, 0.2), (0.75, 0.0, -0.3)), Cylinder(0.03, 0.2, (0.9, 0.5, 0.0)),
                  (Box((0.12, 0.12, 0.3), tuple(hand)),))
    checker = CollisionChecker(panda, scene)
    assert not checker.in_collision(start) and not checker.in_collision(goal)
    assert not checker.trajectory_collision_free(straight_line(start, goal, 64))
    result = Chomp().solve(Problem(panda, scene, start, goal))
    assert result.status == "converged", result.message
    assert result.collision_free
    assert result.trajectory.shape == (64, 7)
    np.testing.assert_array_equal(result.trajectory[0], start)
    np.testing.assert_array_equal(result.trajectory[-1], goal)
    np.testing.assert_array_equal(result.goal, goal)
    assert result.cost == pytest.approx(result.cost_prior + result.cost_obstacle)
    assert result.cost == pytest.approx(result.cost_history[-1])
    assert result.cost < result.cost_history[0]
    assert result.iterations < 200 and result.wall_s > 0


# ------------------------------------------------------------------------------ goal set
@pytest.fixture(scope="module")
def post_scene():
    """A bottle with a post 13 cm to its left: goals approaching from that side are expensive."""
    target = Cylinder(0.03, 0.2, (0.55, 0.0, 0.3))
    return Scene(TABLE, target, (Box((0.06, 0.06, 0.3), (0.55, 0.13, 0.35)),))


@pytest.fixture(scope="module")
def post_goals(panda, post_scene):
    return build_goal_set(panda, post_scene, panda.nominal, n_yaw=8)


def test_goal_set_chomp_slides_to_a_cheaper_yaw_and_beats_fixed_goal_chomp(panda, post_scene, post_goals):
    start = panda.nominal
    goal = next(g for g in post_goals.goals if g.yaw_index == 3)     # yaw 135°, towards the post
    region = post_goals.region
    problem = Problem(panda, post_scene, start, goal.q, region)
    fixed = Chomp().solve(problem)
    free = GoalSetChomp().solve(problem)
    assert fixed.status == free.status == "converged"
    assert free.collision_free
    final_yaw = region.yaw_of(panda, free.goal)
    assert abs(np.degrees(final_yaw - goal.yaw)) > 15.0                 # the goal moved on the set
    assert free.cost < 0.9 * fixed.cost
    # the yaw it slid to is a cheaper goal in its own right
    there = Chomp().solve(Problem(panda, post_scene, start, free.goal, region))
    assert there.cost < fixed.cost


def test_goal_set_chomp_ends_on_the_goal_set(panda, post_scene, post_goals):
    for g in post_goals.goals:
        problem = Problem(panda, post_scene, panda.nominal, g.q, post_goals.region)
        result = GoalSetChomp().solve(problem)
        assert result.status == "converged", result.message
        assert np.linalg.norm(post_goals.region.residual(panda, result.goal)) <= 1e-4
        np.testing.assert_array_equal(result.trajectory[-1], result.goal)
        assert np.all(result.trajectory >= panda.lower) and np.all(result.trajectory <= panda.upper)


def test_init_trajectory_from_another_situation_is_resampled_and_attached(panda, post_scene, post_goals):
    g = post_goals.goals[0]
    other_start = np.clip(panda.nominal + 0.3, panda.lower, panda.upper)
    init = via_point(other_start, 0.5 * (other_start + g.q) + 0.2, g.q + 0.05, 23)   # not on the region
    problem = Problem(panda, post_scene, panda.nominal, g.q, post_goals.region)
    result = GoalSetChomp().solve(problem, init=init)
    assert result.trajectory.shape == (64, 7)
    np.testing.assert_array_equal(result.trajectory[0], panda.nominal)
    assert result.status == "converged"
    assert np.linalg.norm(post_goals.region.residual(panda, result.goal)) <= 1e-4
    fixed = Chomp().solve(problem, init=init)
    np.testing.assert_array_equal(fixed.trajectory[[0, -1]], np.stack([panda.nominal, g.q]))


# ------------------------------------------------------------------------------ failures
def test_nan_in_the_initial_trajectory_is_diverged(panda, post_scene, post_goals):
    g = post_goals.goals[0]
    init = straight_line(panda.nominal, g.q, 64)
    init[20, 3] = np.nan
    for optimizer in (Chomp(), GoalSetChomp(), Chomp(fused=False)):
        result = optimizer.solve(Problem(panda, post_scene, panda.nominal, g.q, post_goals.region), init=init)
        assert result.status == "diverged"
        assert np.isnan(result.cost) and not result.collision_free
        assert "non-finite" in result.message


def test_a_bad_problem_is_an_error_value(panda, post_scene, post_goals):
    g = post_goals.goals[0]
    no_region = GoalSetChomp().solve(Problem(panda, post_scene, panda.nominal, g.q, None))
    assert no_region.status == "error" and "region" in no_region.message
    wrong_shape = Chomp().solve(Problem(panda, post_scene, panda.nominal, g.q), init=np.zeros((10, 3)))
    assert wrong_shape.status == "error" and "joints" in wrong_shape.message
    assert isinstance(wrong_shape, OptimizerResult)


# ------------------------------------------------------------------------------ Fig. 1
def test_fig1_toy_has_two_basins_with_different_costs():
    """A point robot from (0, 0) to (1, 0) past a disc just left of the line: CHOMP started left
    of the disc ends left, started right ends right, and right is cheaper (paper §2.3, Fig. 1)."""
    field = PointRobotField(center=(0.5, 0.05), radius=0.2, collision_clearance=0.1)
    metric = smoothness_metric(64, False)
    start, goal = np.zeros(2), np.array([1.0, 0.0])
    runs = {}
    for side, via in (("left", (0.5, 0.4)), ("right", (0.5, -0.4)), ("straight", None)):
        xi0 = straight_line(start, goal, 64) if via is None else via_point(start, np.array(via), goal, 64)
        runs[side] = covariant_descent(
            xi0, field, metric, chomp_step, learning_rate=1.0, learning_rate_decay=0.5,
            smoothness_cost_weight=0.05, obstacle_cost_weight=1.0, max_iterations=500,
            convergence_tolerance=1e-6, joint_update_limit=0.1)
    for side, run in runs.items():
        assert run.status == "converged", side
        assert np.all(field.signed_distance(run.trajectory)[0] > 0.0), side    # out of the disc
    mid = {side: run.trajectory[32, 1] for side, run in runs.items()}
    assert mid["left"] > 0.25 and mid["right"] < -0.2          # two different local optima
    assert runs["right"].cost < 0.9 * runs["left"].cost         # with different costs
    assert mid["straight"] < 0.0                                 # the straight line falls right
    assert runs["straight"].cost == pytest.approx(runs["right"].cost, rel=1e-3)


# ------------------------------------------------------------------------------ plugin
def test_plugins_register_their_optimizers_and_follow_the_estimator_contract():
    registered = {}
    chomp_module.harness_register_optimizers(lambda name, factory: registered.setdefault(name, factory))
    goalset_module.harness_register_optimizers(lambda name, factory: registered.setdefault(name, factory))
    assert registered == {"chomp": Chomp, "goalset_chomp": GoalSetChomp}
    opt = GoalSetChomp(learning_rate=3.0, n_waypoints=32)
    assert isinstance(opt, Optimizer) and opt.name == "goalset_chomp" and Chomp.name == "chomp"
    assert opt.get_params()["learning_rate"] == 3.0
    twin = clone(opt)
    assert twin.get_params() == opt.get_params() and twin is not opt


def test_entry_points_expose_both_optimizers():
    from harness.plugins import get_plugin_manager

    pm = get_plugin_manager(strict=True, refresh=True)
    assert {"chomp", "goalset_chomp"} <= set(pm.names("optimizers"))
    assert isinstance(pm.create("optimizers", "goalset_chomp", max_iterations=10), GoalSetChomp)


def test_warm_up_compiles_both_loops_and_is_found_on_both_classes():
    assert chomp_module.warm_up() > 0.0
    assert GoalSetChomp.warm_up("panda") > 0.0 and callable(Chomp.warm_up)
