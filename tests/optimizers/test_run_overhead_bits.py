"""The per-run work around the compiled descent, made cheaper, gives the very same results.

:meth:`GoalSetChomp._finish` no longer re-evaluates the obstacle field when the final projection
leaves the trajectory's bits alone (it reuses the loop's w f_obs of that iterate), and
:meth:`Chomp.obstacle_field` shares one field per robot, scene and obstacle parameters. Here both
are held bitwise to the plain path they replaced, kept below: every field of
:class:`~harness.api.OptimizerResult` of Goal Set CHOMP and CHOMP runs over the goals of two
scenes, through the compiled and the Python loop.
"""

from __future__ import annotations

import numpy as np
import pytest
from harness_plugins.optimizers import chomp as chomp_module
from harness_plugins.optimizers.chomp import Chomp
from harness_plugins.optimizers.goalset_chomp import RESULT_TOL, GoalSetChomp, project_goal

from harness.api import Problem
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

SCENES = (
    Scene(table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
          target=Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3)),
          obstacles=(Box(size=(0.06, 0.08, 0.25), position=(0.45, 0.3, 0.325)),
                     Cylinder(radius=0.04, height=0.3, position=(0.62, -0.2, 0.35)),
                     Box(size=(0.1, 0.05, 0.15), position=(0.3, -0.28, 0.275)))),
    Scene(table=Box(size=(0.8, 1.2, 0.2), position=(0.7, 0.0, 0.1)),
          target=Cylinder(radius=0.035, height=0.22, position=(0.5, 0.15, 0.31)),
          obstacles=(Box(size=(0.08, 0.08, 0.3), position=(0.5, -0.05, 0.35)),
                     Cylinder(radius=0.05, height=0.25, position=(0.35, 0.3, 0.325)))),
)


class _PlainField:
    """The plain path's ``obstacle_field``: a fresh field for every run."""

    def obstacle_field(self, problem):
        cls = chomp_module._obstacle_cost_class(self.backend)
        return cls(problem.robot, problem.scene, self.collision_clearance, self.include_target,
                   approach_fraction=self.target_approach_fraction)


class PlainChomp(_PlainField, Chomp):
    pass


class PlainGoalSetChomp(_PlainField, GoalSetChomp):
    """Goal Set CHOMP with the finish as it was: the field evaluated again after the projection."""

    def _finish(self, problem, metric, field, run):
        xi = run.trajectory
        robot = problem.robot
        q, residual = project_goal(robot, problem.region, xi[-1])
        a = metric.A_inv[:, -1]
        xi[metric.free] += np.outer(a / a[-1], q - xi[-1])
        np.clip(xi[metric.free], robot.lower, robot.upper, out=xi[metric.free])
        xi[-1] = q
        f_obs, _ = field(xi)
        prior = self.smoothness_cost_weight * metric.cost(xi)
        obstacle = self.obstacle_cost_weight * f_obs
        run.cost_prior, run.cost_obstacle, run.cost = prior, obstacle, prior + obstacle
        run.cost_history = np.append(run.cost_history, run.cost)
        if residual > RESULT_TOL:
            run.status = "error"
            run.message = f"the final goal is off the goal set: |h| = {residual:.2e} > {RESULT_TOL:g}"
        return run


def _bits(result) -> tuple:
    return (result.trajectory.tobytes(), np.float64(result.cost).tobytes(), np.float64(result.cost_prior).tobytes(),
            np.float64(result.cost_obstacle).tobytes(), result.status, result.iterations, result.goal.tobytes(),
            result.collision_free, result.message, np.asarray(result.cost_history).tobytes())


@pytest.fixture(scope="module")
def problems():
    robot = load_robot("panda")
    out = []
    for scene in SCENES:
        goal_set = build_goal_set(robot, scene, robot.nominal, n_yaw=8)
        out += [Problem(robot, scene, robot.nominal, g.q, goal_set.region) for g in goal_set.goals]
    assert len(out) >= 8
    return out


@pytest.mark.parametrize("params", [{}, {"max_iterations": 25}, {"fused": False, "max_iterations": 40}],
                         ids=["defaults", "budget", "python-loop"])
def test_goalset_chomp_results_bitwise_as_the_plain_path(problems, params):
    reused = []
    original = GoalSetChomp._finish

    def spy(self, problem, metric, field, run):
        before = run.cost_obstacle
        out = original(self, problem, metric, field, run)
        reused.append(out.cost_obstacle is before)
        return out

    GoalSetChomp._finish = spy
    try:
        new = [_bits(GoalSetChomp(**params).solve(p)) for p in problems]
    finally:
        GoalSetChomp._finish = original
    old = [_bits(PlainGoalSetChomp(**params).solve(p)) for p in problems]
    assert new == old
    # the shortcut is taken by most runs and skipped by some, so both branches are held here
    assert 0 < sum(reused) < len(reused) or params.get("max_iterations") == 25


def test_chomp_results_bitwise_as_the_plain_path(problems):
    new = [_bits(Chomp(max_iterations=60).solve(p)) for p in problems]
    old = [_bits(PlainChomp(max_iterations=60).solve(p)) for p in problems]
    assert new == old


def test_the_field_is_shared_per_robot_scene_and_parameters(problems):
    p, q = problems[0], problems[-1]
    assert p.scene is not q.scene
    opt = GoalSetChomp()
    assert opt.obstacle_field(p) is opt.obstacle_field(p)
    assert opt.obstacle_field(p) is not opt.obstacle_field(q)
    assert opt.obstacle_field(p) is not GoalSetChomp(collision_clearance=0.05).obstacle_field(p)
    assert opt.obstacle_field(p) is not GoalSetChomp(include_target=False).obstacle_field(p)
    assert opt.obstacle_field(p) is not GoalSetChomp(target_approach_fraction=0.3).obstacle_field(p)
    assert opt.obstacle_field(p) is not GoalSetChomp(backend="reference").obstacle_field(p)


def test_the_projection_norm_is_numpys():
    from harness_plugins.optimizers.goalset_chomp import _norm

    rng = np.random.default_rng(5)
    for scale in (1e-12, 1e-7, 1e-3, 1.0, 1e3):
        for h in rng.normal(0, scale, (2000, 5)):
            assert np.float64(_norm(h)).tobytes() == np.float64(np.linalg.norm(h)).tobytes()
