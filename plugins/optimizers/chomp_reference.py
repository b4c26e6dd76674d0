"""Plain reference implementation of CHOMP's obstacle cost and gradient (docs/design.md §5, §8).

No tricks: every waypoint goes through pinocchio (:meth:`Robot.sphere_centers`,
:meth:`Robot.sphere_jacobians`) and the scene's vectorised SDF
(:meth:`Scene.signed_distance_and_gradient`), then the discrete arc-length functional of
:mod:`harness_plugins.optimizers.arc_length` is differentiated by the chain rule.

The target is a field of its own (allowed contact, :mod:`harness.world.contact`): a sphere's
potential is c(d_scene) + w_ts c(d_target), with d_scene the clearance to the table and clutter,
d_target to the bottle, and w_ts the allowed-contact weight (1 for links that may not touch the
bottle; fading from 1 to 0 over the final approach for the hand and fingers). The fast kernel
(:mod:`harness_plugins.optimizers.chomp_kernel`) is tested against this to 1e-8 relative.
"""

from __future__ import annotations

import numpy as np
from harness_plugins.optimizers.arc_length import arc_length_cost_and_forces

from harness.world.contact import DEFAULT_APPROACH_FRACTION, sphere_target_weights
from harness.world.potential import obstacle_potential, obstacle_potential_grad
from harness.world.scene import arrays_signed_distance_and_gradient, primitives_to_arrays


class ReferenceObstacleCost:
    """f_obs[ξ] and ∇f_obs of the robot's body spheres in a scene.

    Parameters
    ----------
    robot : harness.world.robot.Robot
    scene : harness.world.scene.Scene
    collision_clearance : float
        ε of the obstacle potential, metres.
    include_target : bool
        Whether the target bottle is an obstacle.
    approach_fraction : float
        a of the allowed-contact rule (:func:`harness.world.contact.sphere_target_weights`).
    """

    def __init__(self, robot, scene, collision_clearance: float, include_target: bool = True,
                 approach_fraction: float = DEFAULT_APPROACH_FRACTION):
        self.robot = robot
        self.scene = scene
        self.collision_clearance = collision_clearance
        self.include_target = include_target
        self.approach_fraction = approach_fraction
        self._target = primitives_to_arrays([scene.target])

    def sphere_terms(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per waypoint and sphere: centres X (T,S,3), Jacobians (T,S,3,n), c (T,S), ∇c (T,S,3)."""
        X = np.stack([self.robot.sphere_centers(q) for q in xi])
        J = np.stack([self.robot.sphere_jacobians(q) for q in xi])
        T, S = X.shape[:2]
        eps = self.collision_clearance
        r = self.robot.sphere_radius[None, :]
        d, grad_d = self.scene.signed_distance_and_gradient(X.reshape(-1, 3), include_target=False)
        d = d.reshape(T, S) - r
        c = obstacle_potential(d, eps)
        grad_c = obstacle_potential_grad(d, eps)[..., None] * grad_d.reshape(T, S, 3)
        if self.include_target:
            w = sphere_target_weights(self.robot, T, self.approach_fraction)
            dt, grad_dt = arrays_signed_distance_and_gradient(self._target, X.reshape(-1, 3))
            dt = dt.reshape(T, S) - r
            c = c + w * obstacle_potential(dt, eps)
            grad_c = grad_c + (w * obstacle_potential_grad(dt, eps))[..., None] * grad_dt.reshape(T, S, 3)
        return X, J, c, grad_c

    def __call__(self, xi: np.ndarray) -> tuple[float, np.ndarray]:
        """f_obs and its gradient with respect to every row of the (T, n) trajectory ``xi``."""
        xi = np.asarray(xi, dtype=float)
        X, J, c, grad_c = self.sphere_terms(xi)
        f, F = arc_length_cost_and_forces(c, grad_c, X)
        grad = np.einsum("tsin,tsi->tn", J, F)
        return f, grad
