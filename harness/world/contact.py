"""Allowed contact with the grasped object: which links may touch the target, and when.

A grasp ends with the hand around the bottle, so the links that close around it (the robot data
file's ``allowed_target_contact``: for the Panda the hand and both fingers) must not pay for being
near it at the goal, or every goal pays an almost constant bottle term that hides the differences
between goals. They must still pay for sweeping through the bottle on the way there. This module is
the one definition of that rule; the optimizers' obstacle cost, the python-fcl judge of final
trajectories, the goal filter, the features and the renders all ask it.

The rule (the allowed-collision matrix of a pick, as MoveIt's pick pipeline sets it between the end
effector and the object for the approach, made smooth so CHOMP's gradient exists):

* Time along a trajectory is normalised, τ = t / (T - 1) for waypoint t of T.
* The **approach** is the last ``approach_fraction`` of the trajectory, τ ≥ 1 - a (default a = 0.2:
  along the straight-line initialisations of the bottle task the grasp frame moves a median 11 cm
  in that time, 4-15 cm from the 10th to the 90th percentile — measured on the 96 straight lines of
  10 situations of the default split, seed 1001 — about the pre-grasp approach distance of a
  typical pick).
* Obstacle cost: the target's potential on an allowed link's sphere is weighted by
  w(τ) = clip((1 - τ) / a, 0, 1) — full weight before the approach, fading linearly to zero at the
  goal. Every other link always pays the full target cost; the table and clutter always count.
* Collision (python-fcl): an allowed link touching the target is not a collision at τ ≥ 1 - a; the
  same contact earlier is one. Any other contact with the target, the table or clutter always is.

A hand sweeping through the bottle in the middle of a trajectory therefore pays the full target cost
and is flagged; the fingers closing around it at the goal cost nothing and are not.
"""

from __future__ import annotations

import numpy as np

DEFAULT_APPROACH_FRACTION = 0.2


def check_approach_fraction(approach_fraction: float) -> float:
    """``approach_fraction`` as a float in (0, 1], or ValueError."""
    a = float(approach_fraction)
    if not 0.0 < a <= 1.0:
        raise ValueError(f"approach_fraction must be in (0, 1], got {approach_fraction}")
    return a


def normalised_times(n_rows: int) -> np.ndarray:
    """τ of each of ``n_rows`` evenly spaced waypoints (0 at the start, 1 at the goal)."""
    if n_rows < 2:
        return np.ones(max(n_rows, 0))
    return np.arange(n_rows) / (n_rows - 1.0)


def target_weight(tau, approach_fraction: float = DEFAULT_APPROACH_FRACTION) -> np.ndarray:
    """w(τ) = clip((1 - τ) / a, 0, 1): the weight of the target's potential on allowed links."""
    a = check_approach_fraction(approach_fraction)
    return np.clip((1.0 - np.asarray(tau, dtype=float)) / a, 0.0, 1.0)


def in_approach(tau, approach_fraction: float = DEFAULT_APPROACH_FRACTION) -> np.ndarray:
    """Whether allowed links may touch the target at τ (τ ≥ 1 - a, with a little slack for rounding)."""
    a = check_approach_fraction(approach_fraction)
    return np.asarray(tau, dtype=float) >= 1.0 - a - 1e-12


def allowed_sphere_mask(robot) -> np.ndarray:
    """(S,) bool: which of the robot's collision spheres belong to links allowed to touch the target."""
    allowed = set(robot.allowed_target_contact)
    return np.array([link in allowed for link in robot.sphere_link], dtype=bool)


def sphere_target_weights(robot, n_rows: int, approach_fraction: float = DEFAULT_APPROACH_FRACTION) -> np.ndarray:
    """(T, S) weight of the target's potential for every waypoint and sphere of a T-row trajectory:
    w(τ_t) on allowed spheres, 1 on the others."""
    w = np.ones((n_rows, len(robot.sphere_radius)))
    mask = allowed_sphere_mask(robot)
    w[:, mask] = target_weight(normalised_times(n_rows), approach_fraction)[:, None]
    return w
