"""The 2-D point robot of the paper's Fig. 1: one round obstacle, two basins of attraction.

A point moves in the plane from a start to a goal past a disc. CHOMP run from an initial
trajectory left of the disc converges to one local optimum, from the right to another; when the
disc is off the start-goal line the two have different costs, and the single bit "left or right"
is the trajectory attribute that picks the basin (paper §2.3). The field plugs into the same
:func:`~harness_plugins.optimizers.covariant.covariant_descent` loop as the Panda: the body point
is the configuration itself (Jacobian = identity) and the obstacle term is the same arc-length
weighted potential.
"""

from __future__ import annotations

import numpy as np
from harness_plugins.optimizers.arc_length import arc_length_cost_and_forces

from harness.world.potential import obstacle_potential, obstacle_potential_grad


class PointRobotField:
    """f_obs and its gradient for a point robot and a disc obstacle.

    Parameters
    ----------
    center : (2,) array-like
        Disc centre.
    radius : float
        Disc radius.
    collision_clearance : float
        ε of the obstacle potential.
    """

    def __init__(self, center=(0.5, 0.05), radius: float = 0.2, collision_clearance: float = 0.1):
        self.center = center
        self.radius = radius
        self.collision_clearance = collision_clearance

    def signed_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the disc (T,) and its gradient (T, 2) at points (T, 2)."""
        diff = np.asarray(points, dtype=float) - np.asarray(self.center, dtype=float)
        r = np.linalg.norm(diff, axis=-1)
        grad = diff / np.maximum(r, 1e-12)[:, None]
        return r - self.radius, grad

    def __call__(self, xi: np.ndarray) -> tuple[float, np.ndarray]:
        xi = np.asarray(xi, dtype=float)
        d, grad_d = self.signed_distance(xi)
        eps = self.collision_clearance
        c = obstacle_potential(d, eps)[:, None]
        grad_c = (obstacle_potential_grad(d, eps)[:, None] * grad_d)[:, None, :]
        f, F = arc_length_cost_and_forces(c, grad_c, xi[:, None, :])
        return f, F[:, 0, :]
