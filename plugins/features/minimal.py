"""The paper's minimal set of six goal features (Dragan, Gordon & Srinivasa, ISRR 2011, §3.1.1).

Every feature is computed from the situation, its goal set and the straight-line trajectories
ξ̄_g from the start ξ[0] to each goal q_g (``FeatureContext.straight_lines``, shape (G, T, n)),
never from an optimizer's result. With x_b(q) the world centre and r_b the radius of body sphere b
(``robot.chain``), sdf the scene's signed distance and c the CHOMP obstacle potential of docs/design.md §5
(:func:`harness.world.potential.obstacle_potential`, clearance ε) on the sphere clearance
d_b(q) = sdf(x_b(q)) − r_b:

======================================  =========================================================
``start_goal_distance``                 ‖q_g − ξ[0]‖₂, configuration space (radians)
``goal_obstacle_cost``                  Σ_b c(d_b(q_g))
``straight_line_obstacle_cost``         Σ_{i=0}^{T−1} Σ_b c(d_b(ξ̄_g[i]))  (plain sum, as the paper)
``goal_radius``                         min(L_g, R_g): L_g (R_g) is the number of consecutive yaw
                                        samples to the left (right) of the goal's own sample that have
                                        a collision-free IK solution (``GoalSet.free``), wrapping
                                        around the circle of yaws; at most n_yaw − 1
``elbow_room``                          sdf(x_e(q_g)), e = ``robot.elbow_sphere``: the radius of the
                                        largest obstacle-free sphere centred at the elbow (metres;
                                        negative when the elbow centre is inside an obstacle)
``target_collision``                    (1/m) Σ_{i=T−m}^{T−1} collides(ξ̄_g[i]), collides(q) = 1 when
                                        some body sphere penetrates the target deeper than
                                        ``target_tolerance``: sdf_target(x_b(q)) − r_b < −tolerance
======================================  =========================================================

The scene SDF covers the table, the clutter and the target (for the two costs the target only
with ``include_target``; the elbow room always sees it). The two costs follow the optimizer's
allowed-contact rule (:mod:`harness.world.contact`): the target is a field of its own, c(d_b) =
c(d_scene) + w c(d_target), with w the fading weight on the hand and finger spheres over the final
``approach_fraction`` of the straight line (so ``goal_obstacle_cost`` has no target term for them at
all) and 1 on every other sphere. ``target_collision`` uses the exact
analytic SDF of the target cylinder alone (:func:`harness.world.scene.cylinder_sdf`), not fcl:
it is the sphere body model the optimizer's obstacle term sees, and it vectorises over all
(goal, waypoint, sphere) triples at once.

Forward kinematics and the scene SDF of all G·T straight-line waypoints are one fused numba pass
over ``robot.chain`` and ``scene.arrays()`` (:mod:`harness_plugins.features.sphere_distances`),
checked against pinocchio and ``Scene.signed_distance`` in the tests.
"""

from __future__ import annotations

import numpy as np

from harness import hookimpl
from harness.api import Feature, FeatureContext
from harness.errors import BadInputError


def goal_radius(free: np.ndarray, yaw_index: np.ndarray) -> np.ndarray:
    """min(left, right) run of consecutive collision-free yaw samples around each goal, wrapping.

    ``free`` is ``GoalSet.free`` (n_yaw,); the goal's own sample is not counted, so an isolated
    free sample has radius 0 and a fully free circle radius n_yaw − 1.
    """
    free = np.asarray(free, dtype=bool)
    n_yaw = free.shape[0]
    out = np.empty(len(yaw_index))
    for g, k in enumerate(np.asarray(yaw_index, dtype=int)):
        runs = []
        for step in (-1, 1):
            count = 0
            while count < n_yaw - 1 and free[(k + step * (count + 1)) % n_yaw]:
                count += 1
            runs.append(count)
        out[g] = min(runs)
    return out


class MinimalFeatures(Feature):
    """The six features of paper §3.1.1 (formulas in the module docstring).

    Parameters
    ----------
    clearance : float
        ε of the obstacle potential c (metres): obstacles cost from this clearance on. The default,
        0.1 m, is Goal Set CHOMP's default ``collision_clearance``, so the cost features measure
        what the optimizer minimises; set both together in a suite that changes one.
    target_collision_window : int
        m, the number of last straight-line configurations ``target_collision`` looks at (the goal
        configuration included); clipped to the number of waypoints.
    target_tolerance : float
        Penetration depth (metres) into the target a body sphere may have before its configuration
        counts as colliding with it. The fingers straddle the target at every goal; the Panda's
        finger spheres clear a 3 cm bottle by about 1 cm there, so 0 works for it, but a coarser
        sphere model (or a fatter bottle) may need a few millimetres here.
    include_target : bool
        Whether the target is an obstacle in the two cost features (``goal_obstacle_cost``,
        ``straight_line_obstacle_cost``); match the optimizer's ``include_target``. ``elbow_room``
        always sees the whole scene, ``target_collision`` only the target.
    approach_fraction : float
        a of the allowed-contact rule for the two cost features; match the optimizer's
        ``target_approach_fraction`` (default 0.2 for both).
    """

    columns = (
        "start_goal_distance",
        "goal_obstacle_cost",
        "straight_line_obstacle_cost",
        "goal_radius",
        "elbow_room",
        "target_collision",
    )

    def __init__(self, clearance: float = 0.1, target_collision_window: int = 8,
                 target_tolerance: float = 0.0, include_target: bool = True, approach_fraction: float = 0.2):
        self.clearance = clearance
        self.target_collision_window = target_collision_window
        self.target_tolerance = target_tolerance
        self.include_target = include_target
        self.approach_fraction = approach_fraction

    def check_params(self) -> None:
        """Raise on a parameter value no situation could use (``harness validate`` calls this)."""
        if not self.clearance > 0:
            raise BadInputError(f"minimal features: clearance must be positive, got {self.clearance}")
        m = self.target_collision_window
        if isinstance(m, bool) or int(m) != m or m < 1:
            raise BadInputError(
                f"minimal features: target_collision_window must be a positive integer, got {m}"
            )
        if not self.target_tolerance >= 0:
            raise BadInputError(
                f"minimal features: target_tolerance must be >= 0, got {self.target_tolerance}"
            )
        if not 0.0 < self.approach_fraction <= 1.0:
            raise BadInputError(
                f"minimal features: approach_fraction must be in (0, 1], got {self.approach_fraction}"
            )

    def compute(self, context: FeatureContext) -> dict[str, np.ndarray]:
        # numba and the world model load only when features are computed, not at plugin discovery
        from harness.world.contact import sphere_target_weights
        from harness.world.potential import obstacle_potential
        from harness_plugins.features.sphere_distances import sphere_distances

        self.check_params()
        lines = np.asarray(context.straight_lines, dtype=float)
        G, T, n = lines.shape
        robot, scene = context.robot, context.scene
        radius = np.asarray(robot.chain.sphere_radius, dtype=float)
        centres, sdf, target_sdf = sphere_distances(robot.chain, scene.arrays(include_target=False),
                                                    lines.reshape(G * T, n), target=scene.target)
        centres = centres.reshape(G, T, -1, 3)
        cost = obstacle_potential(sdf.reshape(G, T, -1) - radius, self.clearance)  # (G, T, S)
        target_clearance_all = target_sdf.reshape(G, T, -1) - radius                # (G, T, S)
        if self.include_target:
            weight = sphere_target_weights(robot, T, self.approach_fraction)         # (T, S)
            cost = cost + weight * obstacle_potential(target_clearance_all, self.clearance)

        elbow = scene.signed_distance(centres[:, -1, robot.elbow_sphere], include_target=True)

        m = min(int(self.target_collision_window), T)
        collides = (target_clearance_all[:, T - m:] < -self.target_tolerance).any(axis=-1)  # (G, m)

        yaw_index = np.array([g.yaw_index for g in context.goal_set.goals], dtype=int)
        return {
            "start_goal_distance": np.linalg.norm(lines[:, -1] - lines[:, 0], axis=-1),
            "goal_obstacle_cost": cost[:, -1].sum(axis=-1),
            "straight_line_obstacle_cost": cost.sum(axis=(1, 2)),
            "goal_radius": goal_radius(context.goal_set.free, yaw_index),
            "elbow_room": elbow,
            "target_collision": collides.mean(axis=1),
        }


@hookimpl
def harness_register_features(register):
    register("minimal", MinimalFeatures)
