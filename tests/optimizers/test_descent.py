"""The covariant descent loop, the Goal Set CHOMP projected step, and the compiled loop against
the Python one (paper eq. 2; docs/design.md §5)."""

import numpy as np
import pytest
from harness_plugins.optimizers.chomp import Chomp
from harness_plugins.optimizers.chomp_kernel import FastObstacleCost
from harness_plugins.optimizers.covariant import chomp_step, covariant_descent
from harness_plugins.optimizers.covariant_numba import grasp_matches
from harness_plugins.optimizers.goalset_chomp import (
    GoalConstraint,
    GoalSetChomp,
    project_goal,
    projected_step,
)
from harness_plugins.optimizers.trajectory import smoothness_metric, straight_line

from harness.api import Problem
from harness.world.goalset import grasp_region_for


@pytest.fixture(scope="module")
def region(panda, clutter):
    return grasp_region_for(clutter, 0.0, panda)


@pytest.fixture(scope="module")
def grasp_goal(panda, region):
    """A configuration on the grasp region (yaw whatever the projection from nominal gives)."""
    q, residual = project_goal(panda, region, panda.nominal, max_iterations=200)
    assert residual <= 1e-7
    return q


def test_grasp_residual_of_the_compiled_loop_is_the_regions(panda, region, random_trajectories):
    for q in random_trajectories(panda, 1, 6, seed=5)[0]:
        assert grasp_matches(panda, region, q)


def test_projected_step_satisfies_the_linearised_constraint(panda, region, grasp_goal):
    metric = smoothness_metric(16, True)
    xi = straight_line(panda.nominal, grasp_goal + 0.05, 16)   # goal a little off the region
    constraint = GoalConstraint(panda, region)
    G = np.random.default_rng(0).normal(size=(15, panda.n_dof)) * 0.01
    wide = np.full(panda.n_dof, 10.0)
    delta = projected_step(metric, constraint, -wide, wide)(xi, G, 0.5)
    h, C = constraint.at(xi[-1])
    np.testing.assert_allclose(C @ delta[-1], -h, atol=1e-10)       # h + C Δ = 0
    # the gradient part lies in the constraint's tangent space: with h = 0 only it remains
    zero_h = GoalConstraint(panda, region)
    zero_h.at(xi[-1])
    zero_h._h = np.zeros(5)
    tangent = projected_step(metric, zero_h, -wide, wide)(xi, G, 0.5)
    np.testing.assert_allclose(C @ tangent[-1], 0.0, atol=1e-10)


def test_projected_step_holds_goal_joints_at_their_limits(panda, region, grasp_goal):
    metric = smoothness_metric(16, True)
    xi = straight_line(panda.nominal, grasp_goal, 16)
    constraint = GoalConstraint(panda, region)
    lower, upper = panda.lower.copy(), panda.upper.copy()
    upper[0] = lower[0] = grasp_goal[0]          # joint 0 may not move at the goal
    G = np.zeros((15, panda.n_dof))
    G[-1, 0] = -1.0                               # the gradient pushes it
    delta = projected_step(metric, constraint, lower, upper)(xi, G, 0.5)
    assert abs(delta[-1, 0]) < 1e-10
    h, C = constraint.at(xi[-1])
    np.testing.assert_allclose(C @ delta[-1], -h, atol=1e-10)


@pytest.mark.parametrize("cls", [Chomp, GoalSetChomp])
def test_compiled_loop_matches_the_python_loop(panda, clutter, region, grasp_goal, cls):
    problem = Problem(panda, clutter, panda.nominal, grasp_goal, region)
    for max_iterations in (12, 200):
        fused = cls(fused=True, max_iterations=max_iterations)
        plain = cls(fused=False, max_iterations=max_iterations)
        a = fused.descend(problem, fused.initial_trajectory(problem))
        b = plain.descend(problem, plain.initial_trajectory(problem))
        assert (a.status, a.iterations) == (b.status, b.iterations)
        assert a.cost == pytest.approx(b.cost, rel=1e-8)
        np.testing.assert_allclose(a.cost_history, b.cost_history, rtol=1e-8)
        assert np.max(np.abs(a.trajectory - b.trajectory)) <= 1e-8 * np.max(np.abs(b.trajectory))


def test_reference_backend_gives_the_same_run(panda, clutter, region, grasp_goal):
    problem = Problem(panda, clutter, panda.nominal, grasp_goal, region)
    a = GoalSetChomp(max_iterations=8).descend(problem, straight_line(panda.nominal, grasp_goal, 64))
    b = GoalSetChomp(max_iterations=8, backend="reference").descend(problem, straight_line(panda.nominal, grasp_goal, 64))
    np.testing.assert_allclose(a.cost_history, b.cost_history, rtol=1e-8)
    assert np.max(np.abs(a.trajectory - b.trajectory)) <= 1e-8 * np.max(np.abs(b.trajectory))


def test_joint_update_limit_and_joint_limits_hold_every_iteration(panda, clutter):
    field = FastObstacleCost(panda, clutter, 0.1)
    metric = smoothness_metric(32, False)
    goal = np.clip(panda.nominal + 1.5, panda.lower, panda.upper)
    xi = straight_line(panda.nominal, goal, 32)
    seen = []

    def recording(xi_, G, rate):
        seen.append(xi_.copy())
        return chomp_step(xi_, G, rate)

    covariant_descent(xi, field, metric, recording, learning_rate=50.0, learning_rate_decay=1.0,
                      smoothness_cost_weight=0.003, obstacle_cost_weight=1.0, max_iterations=20,
                      convergence_tolerance=0.0, joint_update_limit=0.05, lower=panda.lower, upper=panda.upper)
    steps = np.abs(np.diff(np.array(seen), axis=0))
    assert steps.max() <= 0.05 + 1e-12
    assert np.all(np.array(seen) >= panda.lower - 1e-12) and np.all(np.array(seen) <= panda.upper + 1e-12)


def test_learning_rate_decays_when_the_cost_rises():
    """The smoothness bowl alone, with a step that overshoots it (the prior part of the update is
    -rate·λ·(ξ - ξ_line)): fixed-step descent blows up, the decaying one converges (paper eq. 2
    with a growing η_t)."""
    metric = smoothness_metric(8, False)
    xi0 = straight_line(np.zeros(2), np.ones(2), 8)
    xi0[1:-1] += 0.3

    def no_obstacles(xi):
        return 0.0, np.zeros_like(xi)

    kw = {"smoothness_cost_weight": 1.0, "obstacle_cost_weight": 1.0, "max_iterations": 100,
          "convergence_tolerance": 1e-9, "joint_update_limit": None}
    fixed = covariant_descent(xi0, no_obstacles, metric, chomp_step, learning_rate=2.5, learning_rate_decay=1.0, **kw)
    decayed = covariant_descent(xi0, no_obstacles, metric, chomp_step, learning_rate=2.5, learning_rate_decay=0.5, **kw)
    assert fixed.status == "max_iterations" and fixed.cost > 1e6 * fixed.cost_history[0]
    assert decayed.status == "converged"
    np.testing.assert_allclose(decayed.trajectory, straight_line(np.zeros(2), np.ones(2), 8), atol=1e-4)


def test_nan_mid_run_is_diverged():
    metric = smoothness_metric(8, False)
    calls = []

    def poisoned(xi):
        calls.append(1)
        return (np.nan if len(calls) > 3 else 0.0), np.zeros_like(xi)

    xi0 = straight_line(np.zeros(2), np.ones(2), 8)
    xi0[1:-1] += 0.1
    run = covariant_descent(xi0, poisoned, metric, chomp_step,
                            learning_rate=0.1, learning_rate_decay=0.5, smoothness_cost_weight=1.0,
                            obstacle_cost_weight=1.0, max_iterations=50, convergence_tolerance=0.0,
                            joint_update_limit=None)
    assert run.status == "diverged" and run.iterations == 3
    assert "iteration 3" in run.message


def test_one_compiled_iteration_is_one_python_iteration(panda, clutter, region, grasp_goal):
    from harness_plugins.optimizers.covariant_numba import (
        grasp_arguments,
        metric_arguments,
        one_iteration,
        scratch,
    )

    opt = GoalSetChomp()
    field = FastObstacleCost(panda, clutter, opt.collision_clearance)
    metric = smoothness_metric(64, True)
    xi0 = straight_line(panda.nominal, grasp_goal, 64)
    xi = xi0.copy()
    U = one_iteration(xi, field.args, opt.smoothness_cost_weight, opt.obstacle_cost_weight, opt.learning_rate,
                      opt.joint_update_limit, panda.lower, panda.upper, *metric_arguments(metric), True,
                      grasp_arguments(panda, region), scratch(xi, field.args, True))
    plain = GoalSetChomp(fused=False, max_iterations=1, convergence_tolerance=0.0)
    problem = Problem(panda, clutter, panda.nominal, grasp_goal, region)
    step, _ = plain._step(problem, metric)
    run = covariant_descent(xi0, field, metric, step, learning_rate=opt.learning_rate, learning_rate_decay=0.5,
                            smoothness_cost_weight=opt.smoothness_cost_weight,
                            obstacle_cost_weight=opt.obstacle_cost_weight, max_iterations=1,
                            convergence_tolerance=0.0, joint_update_limit=opt.joint_update_limit,
                            lower=panda.lower, upper=panda.upper)
    assert U == pytest.approx(run.cost_history[0], rel=1e-12)
    assert np.max(np.abs(xi - run.trajectory)) <= 1e-12
    assert np.max(np.abs(xi - xi0)) > 1e-3
