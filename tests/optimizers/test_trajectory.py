"""Trajectory utilities and the smoothness prior f_prior = ½‖Kξ + e‖², A = KᵀK (docs/design.md §5)."""

import numpy as np
import pytest
from harness_plugins.optimizers.trajectory import (
    attach_endpoints,
    resample,
    smoothness_metric,
    straight_line,
    via_point,
)


def test_straight_line_has_the_endpoints_and_equal_steps():
    a, b = np.array([0.0, 1.0, -1.0]), np.array([1.0, -1.0, 2.0])
    xi = straight_line(a, b, 11)
    assert xi.shape == (11, 3)
    np.testing.assert_array_equal(xi[0], a)
    np.testing.assert_allclose(xi[-1], b, atol=1e-15)
    np.testing.assert_allclose(np.diff(xi, axis=0), np.tile((b - a) / 10, (10, 1)), atol=1e-15)


def test_resample_interpolates_in_normalised_time_and_keeps_endpoints():
    xi = via_point(np.zeros(2), np.array([1.0, 2.0]), np.array([2.0, 0.0]), 5)
    out = resample(xi, 9)
    assert out.shape == (9, 2)
    np.testing.assert_array_equal(out[[0, -1]], xi[[0, -1]])
    np.testing.assert_allclose(out[::2], xi, atol=1e-15)  # every other row is an original one
    np.testing.assert_allclose(out[1], 0.5 * (xi[0] + xi[1]))
    line = straight_line(np.zeros(3), np.ones(3), 7)
    np.testing.assert_allclose(resample(line, 64), straight_line(np.zeros(3), np.ones(3), 64), atol=1e-14)
    with pytest.raises(ValueError):
        resample(np.zeros(3), 5)


def test_attach_endpoints_moves_only_the_ends_and_keeps_the_shape():
    xi = via_point(np.zeros(2), np.array([1.0, 1.0]), np.array([2.0, 0.0]), 21)
    start, goal = np.array([0.5, -0.5]), np.array([3.0, 1.0])
    out = attach_endpoints(xi, start, goal)
    np.testing.assert_allclose(out[0], start)
    np.testing.assert_allclose(out[-1], goal)
    # the deformation is linear in time, so second differences (the shape) are unchanged
    np.testing.assert_allclose(np.diff(out, 2, axis=0), np.diff(xi, 2, axis=0), atol=1e-12)
    free = attach_endpoints(xi, start)
    np.testing.assert_allclose(free[-1], xi[-1])


@pytest.mark.parametrize("free_goal", [False, True])
def test_metric_is_the_finite_difference_prior(free_goal):
    T, n = 12, 3
    rng = np.random.default_rng(0)
    xi = rng.normal(size=(T, n))
    m = smoothness_metric(T, free_goal)
    free = xi[m.free]
    e = m.endpoint_term(xi[0], None if free_goal else xi[-1])
    assert m.K.shape == ((T - 1, T - 1) if free_goal else (T - 1, T - 2))
    np.testing.assert_allclose(0.5 * np.sum((m.K @ free + e) ** 2), m.cost(xi), rtol=1e-12)
    np.testing.assert_allclose(m.A, m.K.T @ m.K, atol=1e-12)
    np.testing.assert_allclose(m.A_inv @ m.A, np.eye(len(m.A)), atol=1e-9)
    np.testing.assert_allclose(m.gradient(xi)[m.free], m.A @ free + m.K.T @ e, rtol=1e-10, atol=1e-10)
    # A = tridiag(-1, 2, -1) / dt; the free goal has one neighbour, so its diagonal entry is 1 / dt
    dt = 1.0 / (T - 1)
    expected = (2 * np.eye(len(m.A)) - np.eye(len(m.A), k=1) - np.eye(len(m.A), k=-1)) / dt
    if free_goal:
        expected[-1, -1] = 1.0 / dt
    np.testing.assert_allclose(m.A, expected, atol=1e-9)


def test_prior_of_a_straight_line_is_half_the_squared_distance_for_any_waypoint_count():
    a, b = np.zeros(7), np.linspace(-1, 1, 7)
    for T in (8, 64, 200):
        assert smoothness_metric(T, False).cost(straight_line(a, b, T)) == pytest.approx(0.5 * b @ b, rel=1e-12)


def test_metric_is_cached_and_read_only():
    assert smoothness_metric(64, True) is smoothness_metric(64, True)
    with pytest.raises(ValueError):
        smoothness_metric(64, True).A_inv[0, 0] = 1.0
    with pytest.raises(ValueError):
        smoothness_metric(2, False)
