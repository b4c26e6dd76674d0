"""The allowed-contact rule in the obstacle cost (harness/world/contact.py, docs/design.md):
the hand and fingers pay nothing for the target at the goal and a fading share of it during the
approach; every other link always pays; the fast kernel computes what the reference does; a colliding
final trajectory is a failed run with status ``collision``."""

import numpy as np
import pytest
from harness_plugins.optimizers.chomp import Chomp
from harness_plugins.optimizers.chomp_kernel import FastObstacleCost
from harness_plugins.optimizers.chomp_reference import ReferenceObstacleCost
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp

from harness.api import FAILED_STATUSES, Problem
from harness.world.goalset import build_goal_set
from harness.world.scene import Box, Cylinder, Scene

TABLE = Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1))
EPS = 0.1


@pytest.fixture(scope="module")
def goal(panda):
    scene = Scene(TABLE, Cylinder(0.03, 0.2, (0.45, 0.0, 0.3)))
    gs = build_goal_set(panda, scene, panda.nominal, n_yaw=8)
    return gs.goals[0].q, gs


def _sphere(robot, link: str) -> int:
    return robot.sphere_link.index(link)


def _target_on_sphere(robot, q, s, radius=0.01):
    """A thin bottle around the centre of sphere ``s`` at configuration ``q``."""
    centre = robot.sphere_centers(q)[s]
    return Scene(TABLE, Cylinder(radius, 0.02, tuple(float(v) for v in centre)))


def _line(a, b, n=16):
    return np.linspace(a, b, n)


def _target_term(robot, scene, xi):
    """(T, S) the target's share of every sphere's potential (the scene's table and clutter removed)."""
    with_target = ReferenceObstacleCost(robot, scene, EPS).sphere_terms(xi)[2]
    without = ReferenceObstacleCost(robot, scene, EPS, include_target=False).sphere_terms(xi)[2]
    return with_target - without


def test_finger_sphere_inside_the_target_at_the_goal_costs_nothing(panda, goal):
    q, _ = goal
    s = _sphere(panda, "panda_leftfinger")
    scene = _target_on_sphere(panda, q, s)
    assert scene.signed_distance(panda.sphere_centers(q)[s:s + 1])[0] < 0      # really inside
    assert _target_term(panda, scene, _line(panda.nominal, q))[-1, s] == 0.0
    # the same sphere in the same place pays when it is not the end of the approach
    assert _target_term(panda, scene, _line(q, panda.nominal))[0, s] > 0.5 * EPS


def test_forearm_sphere_inside_the_target_pays_even_at_the_goal(panda, goal):
    q, _ = goal
    s = _sphere(panda, "panda_link5")
    term = _target_term(panda, _target_on_sphere(panda, q, s), _line(panda.nominal, q))
    assert term[-1, s] > 0.5 * EPS          # inside: -d + eps/2 > eps/2


def test_hand_sweeping_through_the_bottle_mid_trajectory_is_penalised(panda, goal):
    q, _ = goal
    scene = Scene(TABLE, Cylinder(0.05, 0.2, (0.45, 0.0, 0.3)))
    through = np.vstack([_line(panda.nominal, q, 9), _line(q, panda.nominal, 9)[1:]])   # q at τ = 0.5
    into = _line(panda.nominal, q, 17)                                                   # q at τ = 1
    hand = [s for s, link in enumerate(panda.sphere_link) if link in panda.allowed_target_contact]
    assert _target_term(panda, scene, through)[8, hand].sum() > 0.0
    assert _target_term(panda, scene, into)[-1, hand].sum() == 0.0
    ref = ReferenceObstacleCost(panda, scene, EPS)
    without = ReferenceObstacleCost(panda, scene, EPS, include_target=False)
    assert ref(through)[0] > without(through)[0]


def test_allowed_contact_fast_kernel_matches_reference(panda, goal):
    q, _ = goal
    scene = Scene(TABLE, Cylinder(0.05, 0.2, (0.45, 0.0, 0.3)),
                  (Box((0.06, 0.08, 0.25), (0.47, 0.14, 0.325)),))
    rng = np.random.default_rng(3)
    for a in (0.2, 0.5):
        ref = ReferenceObstacleCost(panda, scene, EPS, approach_fraction=a)
        fast = FastObstacleCost(panda, scene, EPS, approach_fraction=a)
        for _ in range(3):
            xi = _line(panda.nominal + rng.uniform(-0.3, 0.3, panda.n_dof), q, 24)
            xi[1:-1] += np.sin(np.linspace(0, np.pi, 24))[1:-1, None] * rng.normal(0, 0.1, panda.n_dof)
            f_ref, g_ref = ref(xi)
            f_fast, g_fast = fast(xi)
            assert f_ref > 0
            assert np.isclose(f_fast, f_ref, rtol=1e-10)
            assert np.allclose(g_fast, g_ref, rtol=1e-8, atol=1e-10 * np.abs(g_ref).max())


def test_reference_gradient_with_allowed_contact_matches_finite_differences(panda, goal):
    q, _ = goal
    scene = Scene(TABLE, Cylinder(0.05, 0.2, (0.45, 0.0, 0.3)))
    ref = ReferenceObstacleCost(panda, scene, EPS)
    xi = _line(panda.nominal, q, 12)
    xi[1:-1] += 0.05
    f, g = ref(xi)
    rng = np.random.default_rng(0)
    for _ in range(5):
        t, k = int(rng.integers(8, 12)), int(rng.integers(panda.n_dof))   # inside the approach
        h = 1e-6
        xp, xm = xi.copy(), xi.copy()
        xp[t, k] += h
        xm[t, k] -= h
        fd = (ref(xp)[0] - ref(xm)[0]) / (2 * h)
        assert np.isclose(g[t, k], fd, rtol=1e-5, atol=1e-8)


def test_colliding_final_trajectory_is_a_failed_collision_run(panda, goal):
    q, _ = goal
    # a slab across the straight line, and no iterations to get around it
    wall = Box((0.04, 0.6, 0.6), (0.3, 0.0, 0.6))
    scene = Scene(TABLE, Cylinder(0.03, 0.2, (0.45, 0.0, 0.3)), (wall,))
    problem = Problem(panda, scene, panda.nominal, q)
    result = Chomp(max_iterations=1).solve(problem)
    assert not result.collision_free
    assert result.status == "collision" and "collision" in FAILED_STATUSES
    assert "obstacle_0" in result.message
    # the same optimizer on the free scene does not fail
    free = Chomp(max_iterations=1).solve(Problem(panda, Scene(TABLE, Cylinder(0.03, 0.2, (0.45, 0.0, 0.3))),
                                                 panda.nominal, q))
    assert free.collision_free and free.status != "collision"


def test_goalset_chomp_grasps_the_bottle_without_collision_status(panda, goal):
    q, gs = goal
    scene = Scene(TABLE, Cylinder(0.03, 0.2, (0.45, 0.0, 0.3)))
    result = GoalSetChomp().solve(Problem(panda, scene, panda.nominal, q, gs.region))
    assert result.status in {"converged", "max_iterations"}, result.message
    assert result.collision_free
