"""Body-sphere centres and scene signed distances for many configurations at once.

The minimal features (paper §3.1.1) look at every body sphere of every straight-line waypoint of
every goal: about 13 goals x 64 waypoints x 48 spheres per situation. Two implementations:

- :func:`sphere_centers_batch` — batched numpy forward kinematics of the serial chain
  (:class:`harness.world.robot.KinematicChain`): T_i = T_parent(i) · placement[i] · Rot(axis[i], q_i),
  the plain reference (checked against pinocchio in the tests);
- :func:`sphere_distances` — one fused numba loop doing the same kinematics and the exact SDF of the
  scene's boxes and capped cylinders (the formulas of :mod:`harness.world.scene`, distance only,
  no gradient), checked against ``Robot.sphere_centers`` and ``Scene.signed_distance``. It is what
  the features use: about ten times faster than numpy, and it allocates nothing per point.

``cache=True`` keeps the compiled kernel on disk, so only the first process pays the compile time.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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


@njit(cache=True)
def _kernel(q, parent, placement, axis, sphere_joint, sphere_offset,
            box_R, box_c, box_h, cyl_R, cyl_c, cyl_r, cyl_hh, centres, sdf):
    N, n = q.shape
    S = sphere_joint.shape[0]
    Rw = np.empty((n + 1, 3, 3))
    pw = np.empty((n + 1, 3))
    Rq = np.empty((3, 3))
    M = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            Rw[n, a, b] = 1.0 if a == b else 0.0
        pw[n, a] = 0.0
    for k in range(N):
        for j in range(n):
            par = parent[j] if parent[j] >= 0 else n
            x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
            s, c = np.sin(q[k, j]), np.cos(q[k, j])
            t = 1.0 - c
            Rq[0, 0] = c + t * x * x
            Rq[0, 1] = t * x * y - s * z
            Rq[0, 2] = t * x * z + s * y
            Rq[1, 0] = t * x * y + s * z
            Rq[1, 1] = c + t * y * y
            Rq[1, 2] = t * y * z - s * x
            Rq[2, 0] = t * x * z - s * y
            Rq[2, 1] = t * y * z + s * x
            Rq[2, 2] = c + t * z * z
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for e in range(3):
                        acc += Rw[par, a, e] * placement[j, e, b]
                    M[a, b] = acc
            for a in range(3):
                acc = pw[par, a]
                for e in range(3):
                    acc += Rw[par, a, e] * placement[j, e, 3]
                pw[j, a] = acc
                for b in range(3):
                    acc = 0.0
                    for e in range(3):
                        acc += M[a, e] * Rq[e, b]
                    Rw[j, a, b] = acc
        for sph in range(S):
            j = sphere_joint[sph] if sphere_joint[sph] >= 0 else n
            p0 = pw[j, 0] + Rw[j, 0, 0] * sphere_offset[sph, 0] + Rw[j, 0, 1] * sphere_offset[sph, 1] \
                + Rw[j, 0, 2] * sphere_offset[sph, 2]
            p1 = pw[j, 1] + Rw[j, 1, 0] * sphere_offset[sph, 0] + Rw[j, 1, 1] * sphere_offset[sph, 1] \
                + Rw[j, 1, 2] * sphere_offset[sph, 2]
            p2 = pw[j, 2] + Rw[j, 2, 0] * sphere_offset[sph, 0] + Rw[j, 2, 1] * sphere_offset[sph, 1] \
                + Rw[j, 2, 2] * sphere_offset[sph, 2]
            centres[k, sph, 0] = p0
            centres[k, sph, 1] = p1
            centres[k, sph, 2] = p2
            best = np.inf
            for b in range(box_h.shape[0]):
                d0, d1, d2 = p0 - box_c[b, 0], p1 - box_c[b, 1], p2 - box_c[b, 2]
                q0 = abs(box_R[b, 0, 0] * d0 + box_R[b, 1, 0] * d1 + box_R[b, 2, 0] * d2) - box_h[b, 0]
                q1 = abs(box_R[b, 0, 1] * d0 + box_R[b, 1, 1] * d1 + box_R[b, 2, 1] * d2) - box_h[b, 1]
                q2 = abs(box_R[b, 0, 2] * d0 + box_R[b, 1, 2] * d1 + box_R[b, 2, 2] * d2) - box_h[b, 2]
                o0, o1, o2 = max(q0, 0.0), max(q1, 0.0), max(q2, 0.0)
                d = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2) + min(max(q0, max(q1, q2)), 0.0)
                if d < best:
                    best = d
            for b in range(cyl_r.shape[0]):
                d0, d1, d2 = p0 - cyl_c[b, 0], p1 - cyl_c[b, 1], p2 - cyl_c[b, 2]
                l0 = cyl_R[b, 0, 0] * d0 + cyl_R[b, 1, 0] * d1 + cyl_R[b, 2, 0] * d2
                l1 = cyl_R[b, 0, 1] * d0 + cyl_R[b, 1, 1] * d1 + cyl_R[b, 2, 1] * d2
                l2 = cyl_R[b, 0, 2] * d0 + cyl_R[b, 1, 2] * d1 + cyl_R[b, 2, 2] * d2
                q0 = np.sqrt(l0 * l0 + l1 * l1) - cyl_r[b]
                q1 = abs(l2) - cyl_hh[b]
                o0, o1 = max(q0, 0.0), max(q1, 0.0)
                d = np.sqrt(o0 * o0 + o1 * o1) + min(max(q0, q1), 0.0)
                if d < best:
                    best = d
            sdf[k, sph] = best


def sphere_distances(chain, arrays, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sphere centres (N, S, 3) and the scene SDF at them (N, S) for configurations q (N, n).

    ``arrays`` is a :class:`harness.world.scene.SceneArrays` (``scene.arrays(include_target)``);
    the SDF is the minimum over its primitives, +inf when it has none.
    """
    q = np.ascontiguousarray(q, dtype=float)
    N = q.shape[0]
    S = len(chain.sphere_radius)
    centres = np.empty((N, S, 3))
    sdf = np.empty((N, S))
    f = np.ascontiguousarray
    _kernel(q, f(chain.parent, dtype=np.int64), f(chain.placement, dtype=float), f(chain.axis, dtype=float),
            f(chain.sphere_joint, dtype=np.int64), f(chain.sphere_offset, dtype=float),
            f(arrays.box_rotation, dtype=float).reshape(-1, 3, 3),
            f(arrays.box_position, dtype=float).reshape(-1, 3), f(arrays.box_half, dtype=float).reshape(-1, 3),
            f(arrays.cyl_rotation, dtype=float).reshape(-1, 3, 3),
            f(arrays.cyl_position, dtype=float).reshape(-1, 3),
            f(arrays.cyl_radius, dtype=float).ravel(), f(arrays.cyl_half_height, dtype=float).ravel(),
            centres, sdf)
    return centres, sdf
