"""Body-sphere centres and scene signed distances for many configurations at once.

The minimal features (paper §3.1.1) look at every body sphere of every straight-line waypoint of
every goal: about 13 goals x 64 waypoints x 48 spheres per situation. Two implementations:

- :func:`sphere_centers_batch` — batched numpy forward kinematics of the serial chain
  (:class:`harness.world.robot.KinematicChain`): T_i = T_parent(i) · placement[i] · Rot(axis[i], q_i),
  the plain reference (checked against pinocchio in the tests);
- :func:`sphere_distances` — one fused numba loop doing the same kinematics and the exact SDF of the
  scene's boxes and capped cylinders with the shared kernels of :mod:`harness.world.kernels` (the
  ones the optimizer uses; distance only), checked against ``Robot.sphere_centers`` and
  ``Scene.signed_distance``. It is what the features use: it allocates nothing per point.

``cache=True`` keeps the compiled kernel on disk, so only the first process pays the compile time.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from harness.world import kernels as _kernels
from harness.world.kernels import (
    box_distance,
    cache_depends_on,
    cylinder_sdf,
    forward_kinematics,
    read_only,
    sphere_center,
)


def _rotation_batch(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for one unit axis (3,) and many angles (N,): (N,3,3)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def joint_poses_batch(chain, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (n+1, N, 3, 3) and positions (n+1, N, 3) of every joint for N configurations.

    Index n (= -1) is the base frame (identity), so indexing with ``chain.sphere_joint`` also
    serves spheres fixed to the base.
    """
    q = np.asarray(q, dtype=float)
    N, n = q.shape
    R = np.empty((n + 1, N, 3, 3))
    p = np.empty((n + 1, N, 3))
    R[n] = np.eye(3)
    p[n] = 0.0
    for j in range(n):
        par = int(chain.parent[j])  # parents precede children in a serial chain; -1 picks index n
        placement = chain.placement[j]
        R[j] = R[par] @ placement[:3, :3] @ _rotation_batch(chain.axis[j], q[:, j])
        p[j] = p[par] + R[par] @ placement[:3, 3]
    return R, p


def sphere_centers_batch(chain, q: np.ndarray) -> np.ndarray:
    """World centres (N, S, 3) of the body spheres for configurations ``q`` (N, n), numpy."""
    R, p = joint_poses_batch(chain, q)
    sj = np.asarray(chain.sphere_joint)
    return np.einsum("snij,sj->nsi", R[sj], chain.sphere_offset) + p[sj].transpose(1, 0, 2)


@njit(cache=True, error_model="numpy")
def _kernel(q, parent, placement, axis, sphere_joint, sphere_offset,
            box_R, box_c, box_h, cyl_R, cyl_c, cyl_r, cyl_hh, tgt_R, tgt_c, tgt_r, tgt_hh, centres, sdf, target_sdf):
    N, n = q.shape
    S = sphere_joint.shape[0]
    Rw = np.empty((n, 3, 3))
    ow = np.empty((1, n, 3))
    zw = np.empty((1, n, 3))
    for k in range(N):
        forward_kinematics(q[k], parent, placement, axis, Rw, ow, zw, 0)
        for s in range(S):
            p0, p1, p2 = sphere_center(Rw, ow, 0, sphere_joint[s], sphere_offset, s)
            centres[k, s, 0] = p0
            centres[k, s, 1] = p1
            centres[k, s, 2] = p2
            # distance only: the inlined gradient arithmetic is dead code the compiler drops
            best = np.inf
            for b in range(box_h.shape[0]):
                best = min(best, box_distance(box_R, box_c, box_h, b, p0, p1, p2))
            for b in range(cyl_r.shape[0]):
                best = min(best, cylinder_sdf(cyl_R, cyl_c, cyl_r, cyl_hh, b, p0, p1, p2)[0])
            sdf[k, s] = best
            best = np.inf
            for b in range(tgt_r.shape[0]):
                best = min(best, cylinder_sdf(tgt_R, tgt_c, tgt_r, tgt_hh, b, p0, p1, p2)[0])
            target_sdf[k, s] = best


def sphere_distances(chain, arrays, q: np.ndarray, target=None):
    """Sphere centres (N, S, 3) and the scene SDF at them (N, S) for configurations q (N, n).

    ``arrays`` is a :class:`harness.world.scene.SceneArrays` (``scene.arrays(include_target)``);
    the SDF is the minimum over its primitives, +inf when it has none. With ``target`` (a
    :class:`harness.world.scene.Cylinder`: the scene's bottle) the same pass also returns the
    signed distance of the centres to it alone (N, S), as a third array: the minimal features'
    target clearance, ~40,000 points per situation, in the loop that has each centre at hand
    instead of a numpy pass over them all afterwards.
    """
    q = np.ascontiguousarray(q, dtype=float)
    N = q.shape[0]
    S = len(chain.sphere_radius)
    centres = np.empty((N, S, 3))
    sdf = np.empty((N, S))
    target_sdf = np.empty((N, S))
    f = np.ascontiguousarray

    # the scene read-only, as the obstacle kernel and the collision check pass it: one numba type,
    # so the SDF helpers of harness.world.kernels compile once for all three callers
    r = lambda a, shape: read_only(np.reshape(a, shape))  # noqa: E731
    if target is None:
        tgt = (r(np.zeros((0, 3, 3)), (-1, 3, 3)), r(np.zeros((0, 3)), (-1, 3)), r(np.zeros(0), -1), r(np.zeros(0), -1))
    else:
        tgt = (r(target.rotation, (-1, 3, 3)), r(target.position, (-1, 3)), r([target.radius], -1),
               r([0.5 * target.height], -1))

    _kernel(q, f(chain.parent, dtype=np.int64), f(chain.placement, dtype=float), f(chain.axis, dtype=float),
            f(chain.sphere_joint, dtype=np.int64), f(chain.sphere_offset, dtype=float),
            r(arrays.box_rotation, (-1, 3, 3)), r(arrays.box_position, (-1, 3)), r(arrays.box_half, (-1, 3)),
            r(arrays.cyl_rotation, (-1, 3, 3)), r(arrays.cyl_position, (-1, 3)),
            r(arrays.cyl_radius, -1), r(arrays.cyl_half_height, -1), *tgt,
            centres, sdf, target_sdf)
    return (centres, sdf) if target is None else (centres, sdf, target_sdf)


# the kinematics and SDFs compiled into the kernel: their file keys the cache too
cache_depends_on(globals(), _kernels)
