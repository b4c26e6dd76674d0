"""The arc-length weighted obstacle term: the reference against finite differences, the numba
kernel against the reference (docs/design.md §5, §8: fast paths match the reference to 1e-8 relative)."""

import numpy as np
import pytest
from harness_plugins.optimizers.arc_length import arc_length_cost_and_forces
from harness_plugins.optimizers.chomp_kernel import FastObstacleCost
from harness_plugins.optimizers.chomp_reference import ReferenceObstacleCost
from harness_plugins.optimizers.point_robot import PointRobotField

from harness.world.scene import Box, Scene

EPS = 0.1


def _pieces(reference, xi):
    """How many (waypoint, sphere) pairs lie inside an obstacle and inside the clearance band."""
    X = reference.sphere_terms(xi)[0]
    d = np.stack([reference.scene.signed_distance(x) for x in X]) - reference.robot.sphere_radius
    return int(np.sum(d < 0)), int(np.sum((d >= 0) & (d <= EPS)))


def test_reference_gradient_matches_finite_differences(panda, clutter, random_trajectories):
    ref = ReferenceObstacleCost(panda, clutter, EPS)
    rng = np.random.default_rng(1)
    for xi in random_trajectories(panda, 3, 12, seed=1):
        inside, band = _pieces(ref, xi)
        assert inside > 0 and band > 0, "the test trajectory must exercise all pieces of the potential"
        f, g = ref(xi)
        assert f > 0
        h = 1e-6
        for _ in range(6):
            v = rng.normal(size=xi.shape)
            fd = (ref(xi + h * v)[0] - ref(xi - h * v)[0]) / (2 * h)
            assert np.sum(g * v) == pytest.approx(fd, rel=1e-5, abs=1e-9)
        # and coordinate-wise on the rows with the largest gradient
        t, k = np.unravel_index(np.argmax(np.abs(g)), g.shape)
        e = np.zeros_like(xi)
        e[t, k] = h
        assert g[t, k] == pytest.approx((ref(xi + e)[0] - ref(xi - e)[0]) / (2 * h), rel=1e-5)


@pytest.mark.parametrize("n_waypoints", [64, 17])
def test_kernel_matches_reference(panda, clutter, n_waypoints, random_trajectories):
    ref = ReferenceObstacleCost(panda, clutter, EPS)
    fast = FastObstacleCost(panda, clutter, EPS)
    pieces = np.zeros(2)
    for xi in random_trajectories(panda, 4, n_waypoints, seed=n_waypoints):
        pieces += _pieces(ref, xi)
        f_ref, g_ref = ref(xi)
        f_fast, g_fast = fast(xi)
        assert f_fast == pytest.approx(f_ref, rel=1e-8)
        assert np.max(np.abs(g_fast - g_ref)) <= 1e-8 * np.max(np.abs(g_ref))
    assert np.all(pieces > 0), "the test trajectories must exercise all pieces of the potential"


def test_kernel_matches_reference_without_the_target_and_with_a_wide_clearance(panda, clutter, random_trajectories):
    for eps, include_target in [(0.3, False), (0.02, True)]:
        ref = ReferenceObstacleCost(panda, clutter, eps, include_target)
        fast = FastObstacleCost(panda, clutter, eps, include_target)
        for xi in random_trajectories(panda, 2, 32, seed=7):
            f_ref, g_ref = ref(xi)
            f_fast, g_fast = fast(xi)
            assert f_fast == pytest.approx(f_ref, rel=1e-8)
            assert np.max(np.abs(g_fast - g_ref)) <= 1e-8 * np.max(np.abs(g_ref))


def test_far_from_everything_costs_nothing(panda, random_trajectories):
    far = Scene(table=Box((0.1, 0.1, 0.1), (5.0, 0.0, 0.0)), target=Box((0.1, 0.1, 0.1), (0.0, 5.0, 0.0)))
    xi = random_trajectories(panda, 1, 16, seed=3)[0]
    f, g = FastObstacleCost(panda, far, EPS)(xi)
    assert f == 0.0 and not np.any(g)


def test_discrete_gradient_approaches_the_functional_gradient():
    """As the waypoints get denser, the exact gradient of the discrete functional divided by dt
    tends to CHOMP's ‖ẋ‖[(I - x̂'x̂'ᵀ)∇c - cκ] (Zucker et al. 2013, eq. 15; docs/design.md §5)."""
    field = PointRobotField(center=(0.0, 0.0), radius=0.2, collision_clearance=0.5)
    errors = []
    for T in (41, 81, 161):
        # a quarter circle of radius 0.45 around the disc: curvature 1/0.45, inside the band
        s = np.linspace(0.0, 1.0, T)
        th = 0.5 * np.pi * s
        xi = 0.45 * np.stack([np.cos(th), np.sin(th)], axis=1)
        d, grad_d = field.signed_distance(xi)
        eps = field.collision_clearance
        c = (d - eps) ** 2 / (2 * eps)
        grad_c = ((d - eps) / eps)[:, None] * grad_d
        _, F = arc_length_cost_and_forces(c[:, None], grad_c[:, None, :], xi[:, None, :])
        dt = 1.0 / (T - 1)
        speed = 0.45 * 0.5 * np.pi                       # ‖ẋ‖, constant
        tangent = np.stack([-np.sin(th), np.cos(th)], axis=1)
        kappa = -xi / 0.45 ** 2                          # (I - x̂'x̂'ᵀ) ẍ / ‖ẋ‖², towards the centre
        proj = grad_c - np.sum(grad_c * tangent, axis=1, keepdims=True) * tangent
        functional = speed * (proj - c[:, None] * kappa)
        inner = slice(2, -2)  # rows 1 and T-2 see the one-sided chords of the endpoints
        errors.append(np.max(np.abs(F[inner, 0] / dt - functional[inner])) / np.max(np.abs(functional)))
    assert errors[-1] < 1e-3
    assert errors[0] / errors[-1] > 10  # second-order convergence: 4x the waypoints, ~16x smaller
