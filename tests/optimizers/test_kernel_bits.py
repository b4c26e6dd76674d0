"""The restructured obstacle kernel gives the very bits of the kernel it replaced (docs/design.md §8).

The kernel now runs the kinematics, the group and sphere centres and the joint sweep over all
waypoints at once (vector loops) and sums the forces sphere by sphere; these tests hold it to
``frozen_kernel.py``, the kernel as it was before, on the same host: the same f_obs and gradient
bits on random trajectories through two cluttered scenes (several clearances, with and without
the target), and the same iterates along whole Goal Set CHOMP descents.
"""

import numpy as np
import pytest
from harness_plugins.optimizers.chomp_kernel import FastObstacleCost, chain_arguments, chain_poses
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp
from harness_plugins.optimizers.trajectory import straight_line

from harness.api import Problem
from harness.world.goalset import build_goal_set
from harness.world.kernels import forward_kinematics
from harness.world.scene import Box, Cylinder, Scene
from tests.optimizers.frozen_kernel import FrozenObstacleCost

# the optimizer benchmarks' scene (benchmarks/conftest.py): axis-aligned clutter near the bottle
BENCH_SCENE = Scene(
    table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
    target=Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3)),
    obstacles=(Box(size=(0.06, 0.08, 0.25), position=(0.45, 0.3, 0.325)),
               Cylinder(radius=0.04, height=0.3, position=(0.62, -0.2, 0.35)),
               Box(size=(0.1, 0.05, 0.15), position=(0.3, -0.28, 0.275))),
)


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _poses_per_waypoint(xi, parent, placement, axis):
    T, n = xi.shape
    R = np.empty((T, n, 3, 3))
    O = np.empty((T, n, 3))
    Z = np.empty((T, n, 3))
    for t in range(T):
        forward_kinematics(np.ascontiguousarray(xi[t]), parent, placement, axis, R[t], O, Z, t)
    return R, O, Z


def _batched(xi, parent, placement, axis):
    T, n = xi.shape
    R, O, Z = np.empty((n, 3, 3, T)), np.empty((n, 3, T)), np.empty((n, 3, T))
    chain_poses(np.ascontiguousarray(xi), parent, placement, axis, R, O, Z)
    return R, O, Z


def test_chain_poses_are_forward_kinematics_bit_for_bit(panda, random_trajectories):
    for xi in random_trajectories(panda, 2, 64, seed=11) + random_trajectories(panda, 1, 17, seed=12):
        R, O, Z = _batched(xi, *chain_arguments(panda))
        R_ref, O_ref, Z_ref = _poses_per_waypoint(xi, *chain_arguments(panda))
        assert _same_bits(R, R_ref.transpose(1, 2, 3, 0))
        assert _same_bits(O, O_ref.transpose(1, 2, 0))
        assert _same_bits(Z, Z_ref.transpose(1, 2, 0))


def test_chain_poses_with_tilted_axes_and_a_branching_chain():
    """The Rodrigues branch (axes off z) and a parent that is not the previous joint."""
    rng = np.random.default_rng(4)
    parent = np.array([-1, 0, 1, 1, 3], dtype=np.int64)
    placement = rng.normal(size=(5, 3, 4))
    axis = rng.normal(size=(5, 3))
    axis[2] = (0.0, 0.0, -1.0)             # one z joint the other way round
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    xi = rng.uniform(-3.0, 3.0, size=(9, 5))
    R, O, Z = _batched(xi, parent, placement, axis)
    R_ref, O_ref, Z_ref = _poses_per_waypoint(xi, parent, placement, axis)
    assert _same_bits(R, R_ref.transpose(1, 2, 3, 0))
    assert _same_bits(O, O_ref.transpose(1, 2, 0))
    assert _same_bits(Z, Z_ref.transpose(1, 2, 0))


@pytest.mark.parametrize("eps, include_target", [(0.1, True), (0.3, False), (0.02, True)])
def test_kernel_is_bit_identical_to_the_frozen_kernel(panda, clutter, random_trajectories, eps, include_target):
    costly = 0
    cases = 0
    for scene in (clutter, BENCH_SCENE):
        fast = FastObstacleCost(panda, scene, eps, include_target)
        frozen = FrozenObstacleCost(fast)
        trajectories = random_trajectories(panda, 6, 64, seed=21) + random_trajectories(panda, 3, 17, seed=22)
        # and one that touches nothing: its gradient must be +0.0 everywhere, as before
        trajectories.append(np.tile(panda.nominal + np.array([0, -1.2, 0, -0.2, 0, 3.0, 0])[: panda.n_dof], (8, 1)))
        for xi in trajectories:
            f_new, g_new = fast(xi)
            f_old, g_old = frozen(xi)
            assert _same_bits(f_new, f_old), (f_new, f_old)
            assert _same_bits(g_new, g_old), np.max(np.abs(g_new - g_old))
            costly += f_old > 0
            cases += 1
    assert costly >= cases // 2, "most test trajectories must cost something"


def test_descents_are_bit_identical_to_the_frozen_kernel(panda):
    """Every iterate of four Goal Set CHOMP descents (the Python loop, so that the field can be
    swapped): the same trajectory, costs and iteration count with either kernel."""
    goal_set = build_goal_set(panda, BENCH_SCENE, panda.nominal, n_yaw=16)
    opt = GoalSetChomp(fused=False)
    for goal in goal_set.goals[:4]:
        problem = Problem(panda, BENCH_SCENE, panda.nominal, goal.q, goal_set.region)
        fast = FastObstacleCost(panda, BENCH_SCENE, opt.collision_clearance, opt.include_target)
        xi0 = straight_line(panda.nominal, goal.q, opt.n_waypoints)
        new = opt.descend(problem, xi0, field=fast)
        old = opt.descend(problem, xi0, field=FrozenObstacleCost(fast))
        assert new.iterations == old.iterations and new.iterations > 10
        assert _same_bits(new.trajectory, old.trajectory)
        assert _same_bits(new.cost_history, old.cost_history)
        assert _same_bits([new.cost, new.cost_obstacle], [old.cost, old.cost_obstacle])


def _looked_at(field, T, clear_only=False):
    """(t, s) whose primitives the last call of ``field`` looked at (their memo centre is the
    sphere's), or only those of them found clear (c = 0)."""
    X, C, P = field._work[T][0], field._work[T][1], field._work[T][8]
    looked = np.all(P == X.transpose(2, 0, 1), axis=2)
    return int(np.sum(looked & (C == 0.0) if clear_only else looked))


@pytest.mark.parametrize("eps", [0.1, 0.02])
def test_the_clearance_memo_skips_spheres_and_changes_no_bit(panda, clutter, random_trajectories, eps):
    """Trajectories creeping in small steps from one random trajectory to another and back, as a
    descent's iterates do, through one field whose memo of clear placements persists: every call
    gives the frozen kernel's bits, spheres crossing into ``eps`` included, and the memo spares a
    good share of the clear spheres a fresh field looks at."""
    a, b, c = random_trajectories(panda, 3, 64, seed=31)
    path = [(1 - lam) * a + lam * b for lam in np.linspace(0.0, 1.0, 1000)]
    path += [(1 - lam) * b + lam * c for lam in np.linspace(0.0, 1.0, 1000)] + [a, c, b]  # and big jumps
    fast = FastObstacleCost(panda, clutter, eps, True)
    frozen = FrozenObstacleCost(fast)
    costs = []
    looked_at = {"memo": 0, "fresh": 0, "fresh, found clear": 0}
    for xi in path:
        xi = np.ascontiguousarray(xi)
        fresh = FastObstacleCost(panda, clutter, eps, True)  # an empty memo: looks at every sphere in reach
        f_new, g_new = fast(xi)
        f_old, g_old = frozen(xi)
        assert _same_bits(f_new, f_old) and _same_bits(g_new, g_old), (f_new, f_old)
        f_fresh, _ = fresh(xi)
        assert _same_bits(f_fresh, f_old)
        looked_at["memo"] += _looked_at(fast, 64)
        looked_at["fresh"] += _looked_at(fresh, 64)
        looked_at["fresh, found clear"] += _looked_at(fresh, 64, clear_only=True)
        costs.append(f_old)
    assert min(costs) < max(costs) and max(costs) > 0, "the path must enter and leave the clutter's reach"
    # the memo only ever spares spheres that are clear: here 47 % of them (65 % along descents,
    # whose steps are smaller)
    assert looked_at["fresh"] - looked_at["memo"] > 0.4 * looked_at["fresh, found clear"], looked_at
