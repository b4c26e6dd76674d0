"""The paper's minimal set of six goal features (Dragan, Gordon & Srinivasa, ISRR 2011, §3.1.1).

Every feature is computed from the situation, its goal set and the straight-line trajectories
ξ̄_g from the start ξ[0] to each goal q_g (``FeatureContext.straight_lines``, shape (G, T, n)),
never from an optimizer's result. With x_b(q) the world centre and r_b the radius of body sphere b
(``robot.chain``), sdf the scene's signed distance and c the CHOMP obstacle potential of DESIGN §5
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

The scene SDF includes the table, the clutter and the target. ``target_collision`` uses the exact
analytic SDF of the target cylinder alone
(:func:`harness.world.scene.cylinder_sdf`, not fcl): it is the same sphere body model the optimizer's
obstacle term sees, and it vectorises over all (goal, waypoint, sphere) triples at once.

Forward kinematics of all G·T straight-line waypoints is one batched pass over
``robot.chain`` (:func:`sphere_centers_batch`), checked against pinocchio in the tests.
"""

from __future__ import annotations

import numpy as np

from harness import hookimpl
from harness.api import Feature, FeatureContext
from harness.errors import BadInputError
from harness.world.potential import obstacle_potential
from harness.world.scene import cylinder_sdf


def _rotation_batch(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for one unit axis (3,) and many angles (N,): (N,3,3)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def joint_poses_batch(chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (n+1, N, 3, 3) and positions (n+1, N, 3) of every joint frame for N
    configurations, T_i = T_parent(i) · placement[i] · Rot(axis[i], q_i) (robot.KinematicChain).

    Index n (i.e. -1) is the base frame (identity), so ``R[chain.sphere_joint]`` also serves
    spheres fixed to the base.
    """
    q = np.asarray(q, dtype=float)
    N, n = q.shape
    R = np.empty((n + 1, N, 3, 3))
    p = np.empty((n + 1, N, 3))
    R[n] = np.eye(3)
    p[n] = 0.0
    for j in range(n):
        par = int(chain.parent[j])  # parents precede children in a serial chain; -1 picks index n
        rot_p, pos_p = R[par], p[par]
        placement = chain.placement[j]
        R[j] = rot_p @ placement[:3, :3] @ _rotation_batch(chain.axis[j], q[:, j])
        p[j] = pos_p + rot_p @ placement[:3, 3]
    return R, p


def sphere_centers_batch(chain, q: np.ndarray) -> np.ndarray:
    """World centres (N, S, 3) of the body spheres for configurations ``q`` (N, n)."""
    R, p = joint_poses_batch(chain, q)
    sj = np.asarray(chain.sphere_joint)
    return (np.einsum("snij,sj->nsi", R[sj], chain.sphere_offset) + p[sj].transpose(1, 0, 2))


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


def target_signed_distance(scene, points: np.ndarray) -> np.ndarray:
    """Exact signed distance of points (..., 3) to the target cylinder alone."""
    target = scene.target
    pts = np.asarray(points, dtype=float)
    d, _ = cylinder_sdf(
        target.rotation[None], np.asarray(target.position, dtype=float)[None],
        np.array([target.radius], dtype=float), np.array([0.5 * target.height]), pts.reshape(-1, 3),
    )
    return d[0].reshape(pts.shape[:-1])


class MinimalFeatures(Feature):
    """The six features of paper §3.1.1 (formulas in the module docstring).

    Parameters
    ----------
    clearance : float
        ε of the obstacle potential c (metres): obstacles cost from this clearance on. Use the
        optimizer's value so the two cost features measure what the optimizer will minimise.
    target_collision_window : int
        m, the number of last straight-line configurations ``target_collision`` looks at (the goal
        configuration included); clipped to the number of waypoints.
    target_tolerance : float
        Penetration depth (metres) into the target a sphere may have before its configuration
        counts as colliding; the body spheres over-approximate the fingers, which close around the
        target at every goal.
    """

    columns = (
        "start_goal_distance",
        "goal_obstacle_cost",
        "straight_line_obstacle_cost",
        "goal_radius",
        "elbow_room",
        "target_collision",
    )

    def __init__(self, clearance: float = 0.05, target_collision_window: int = 8, target_tolerance: float = 0.0):
        self.clearance = clearance
        self.target_collision_window = target_collision_window
        self.target_tolerance = target_tolerance

    def _check_params(self) -> None:
        if not self.clearance > 0:
            raise BadInputError(f"minimal features: clearance must be positive, got {self.clearance}")
        if int(self.target_collision_window) != self.target_collision_window or self.target_collision_window < 1:
            raise BadInputError(
                f"minimal features: target_collision_window must be a positive integer, "
                f"got {self.target_collision_window}"
            )
        if not self.target_tolerance >= 0:
            raise BadInputError(f"minimal features: target_tolerance must be >= 0, got {self.target_tolerance}")

    def compute(self, context: FeatureContext) -> dict[str, np.ndarray]:
        self._check_params()
        lines = np.asarray(context.straight_lines, dtype=float)
        G, T, n = lines.shape
        chain = context.robot.chain
        radius = np.asarray(chain.sphere_radius, dtype=float)
        centres = sphere_centers_batch(chain, lines.reshape(G * T, n)).reshape(G, T, -1, 3)
        S = centres.shape[2]
        sdf = context.scene.signed_distance(centres.reshape(-1, 3), include_target=True).reshape(G, T, S)
        cost = obstacle_potential(sdf - radius, self.clearance)  # (G, T, S)

        m = min(int(self.target_collision_window), T)
        tail = centres[:, T - m:]
        target_clearance = target_signed_distance(context.scene, tail) - radius
        collides = (target_clearance < -self.target_tolerance).any(axis=-1)  # (G, m)

        yaw_index = np.array([g.yaw_index for g in context.goal_set.goals], dtype=int)
        return {
            "start_goal_distance": np.linalg.norm(lines[:, -1] - lines[:, 0], axis=-1),
            "goal_obstacle_cost": cost[:, -1].sum(axis=-1),
            "straight_line_obstacle_cost": cost.sum(axis=(1, 2)),
            "goal_radius": goal_radius(context.goal_set.free, yaw_index),
            "elbow_room": sdf[:, -1, context.robot.elbow_sphere],
            "target_collision": collides.mean(axis=1),
        }


@hookimpl
def harness_register_features(register):
    register("minimal", MinimalFeatures)
