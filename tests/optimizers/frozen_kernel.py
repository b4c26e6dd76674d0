"""The obstacle kernel as it was on 2026-12-15 (commit a75919c), frozen as the bitwise reference of
:mod:`harness_plugins.optimizers.chomp_kernel` (``test_kernel_bits.py``; docs/design.md §8).

The kernel was restructured for speed (kinematics, centres and the joint sweep over all waypoints
at once) on the promise that no result changes by a single bit. Frozen outputs would tie the test
to one CPU and libm (sin/cos bits may differ between hosts); this copy, run on the same host as
the new kernel, does not. It calls the same shared helpers of :mod:`harness.world.kernels`. Not
used outside the tests.
"""

from __future__ import annotations

import numpy as np
from harness_plugins.optimizers import arc_length as _arc_length
from harness_plugins.optimizers.arc_length import TANGENT_EPS
from numba import njit

from harness.world import kernels as _kernels
from harness.world.kernels import (
    box_distance,
    box_sdf,
    cache_depends_on,
    cylinder_sdf,
    forward_kinematics,
    sphere_center,
)


def workspace(T: int, n: int, S: int) -> tuple[np.ndarray, ...]:
    """Scratch arrays of :func:`obstacle_cost_and_gradient` for T waypoints, n joints, S spheres.

    Allocated once per (T, n, S) and reused: fresh ~300 kB buffers on every call cost more than
    the kinematics (large allocations come back from the OS as new pages).
    """
    return (np.empty((T, S, 3)), np.empty((T, S)), np.empty((T, S, 3)), np.empty((T, S)),
            np.empty((T, S, 3)), np.empty((T, n, 3)), np.empty((T, n, 3)))


@njit(cache=True, inline="always", error_model="numpy")  # tiny: costs no compile time inlined
def _potential(d, eps):
    """CHOMP's potential c(d) and dc/dd (harness.world.potential), (0, 0) beyond ``eps``."""
    if d < 0.0:
        return -d + 0.5 * eps, -1.0
    if d <= eps:
        return (d - eps) * (d - eps) / (2.0 * eps), (d - eps) / eps
    return 0.0, 0.0


@njit(cache=True, error_model="numpy")
def obstacle_cost_and_gradient(
    xi, parent, placement, axis, sphere_joint, sphere_offset, sphere_radius,
    group_center, group_radius, sphere_reach,
    box_R, box_p, box_half, box_bound, cyl_R, cyl_p, cyl_r, cyl_hh, cyl_bound, eps,
    target_cyl, sphere_allowed, approach, grad,
    X, C, G, W, U, Ow, Zw,
):
    """f_obs of trajectory ``xi`` (T, n); writes ∇f_obs into ``grad`` (T, n).

    The target is a field of its own (allowed contact, :mod:`harness.world.contact`): cylinder
    ``target_cyl`` (-1: no target) is left out of the scene's minimum and its potential is added
    with the weight w = clip((1 - τ) / a, 0, 1), τ = t / (T - 1), a = ``approach``, on the spheres
    with ``sphere_allowed[s]`` (the hand and fingers), 1 on every other sphere: a sphere's potential
    is c(d_scene) + w c(d_target).

    Chain arrays as in :class:`KinematicChain`, scene arrays as in :class:`SceneArrays`.
    ``group_center`` (n,3) / ``group_radius`` (n,) bound all spheres moving with joint k (centre in
    the joint frame), ``sphere_reach`` (S,) is each sphere's distance from its group's centre plus
    its radius; ``box_bound`` / ``cyl_bound`` are the primitives' bounding-sphere radii about
    their centres; ``eps`` is the clearance of the potential. ``X .. Zw`` is the scratch space of
    :func:`workspace` (any contents).
    """
    T, n = xi.shape
    S = sphere_radius.shape[0]
    nb = box_half.shape[0]
    nc = cyl_r.shape[0]
    Rw_all = np.empty((T, n, 3, 3))  # kept per waypoint: centres of far spheres are computed late
    box_near = np.empty((n, nb))
    cyl_near = np.empty((n, nc))
    group_closest = np.empty(n)
    prev_center = np.empty((n, 3))
    box_bound_lo = np.full((n, nb), -np.inf)   # lower bounds on sdf(group centre), see below
    cyl_bound_lo = np.full((n, nc), -np.inf)
    # waypoints where sphere s costs something lie in [first[s], last[s]] (empty: first > last)
    first = np.full(S, T, dtype=np.int64)
    last = np.full(S, -1, dtype=np.int64)
    # ---- kinematics, distances and potentials
    for t in range(T):
        Rw = Rw_all[t]
        forward_kinematics(xi[t], parent, placement, axis, Rw, Ow, Zw, t)
        # distance of each primitive from joint k's sphere group: the SDF at the group's centre (the
        # SDF is 1-Lipschitz, so a sphere ρ from the centre is at least sdf(centre) - ρ from the
        # primitive); inf = the whole group is out of reach. Between waypoints the centre moves by
        # `step`, so the last exact value minus the distance moved since is a lower bound, and the
        # SDF is only evaluated again once that bound comes within reach.
        for k in range(n):
            gc0 = Rw[k, 0, 0] * group_center[k, 0] + Rw[k, 0, 1] * group_center[k, 1] + Rw[k, 0, 2] * group_center[k, 2] + Ow[t, k, 0]
            gc1 = Rw[k, 1, 0] * group_center[k, 0] + Rw[k, 1, 1] * group_center[k, 1] + Rw[k, 1, 2] * group_center[k, 2] + Ow[t, k, 1]
            gc2 = Rw[k, 2, 0] * group_center[k, 0] + Rw[k, 2, 1] * group_center[k, 1] + Rw[k, 2, 2] * group_center[k, 2] + Ow[t, k, 2]
            step = 0.0
            if t > 0:
                e0 = gc0 - prev_center[k, 0]
                e1 = gc1 - prev_center[k, 1]
                e2 = gc2 - prev_center[k, 2]
                step = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            prev_center[k, 0] = gc0
            prev_center[k, 1] = gc1
            prev_center[k, 2] = gc2
            reach = group_radius[k] + eps
            for b in range(nb):
                box_bound_lo[k, b] -= step
                box_near[k, b] = np.inf
                if box_bound_lo[k, b] <= reach:
                    dg = box_distance(box_R, box_p, box_half, b, gc0, gc1, gc2)
                    box_bound_lo[k, b] = dg
                    if dg <= reach:
                        box_near[k, b] = dg
            for b in range(nc):
                cyl_bound_lo[k, b] -= step
                cyl_near[k, b] = np.inf
                if cyl_bound_lo[k, b] <= reach:
                    dg = cylinder_sdf(cyl_R, cyl_p, cyl_r, cyl_hh, b, gc0, gc1, gc2)[0]
                    cyl_bound_lo[k, b] = dg
                    if dg <= reach:
                        cyl_near[k, b] = dg
        for k in range(n):
            closest = np.inf
            for b in range(nb):
                closest = min(closest, box_near[k, b])
            for b in range(nc):
                closest = min(closest, cyl_near[k, b])
            group_closest[k] = closest
        for s in range(S):
            # G[t, s] is only read where C[t, s] > 0, so it is not cleared
            C[t, s] = 0.0
            j = sphere_joint[s]
            if j < 0:
                # fixed to the base: it never moves, so its arc-length weight and cost are zero
                continue
            # sdf(group centre) - ρ_s - r_s > eps: out of reach of every primitive; its centre is
            # computed later, and only if a neighbouring waypoint needs it (NaN marks "not yet")
            horizon = eps + sphere_reach[s]
            if group_closest[j] > horizon:
                X[t, s, 0] = np.nan
                continue
            p0, p1, p2 = sphere_center(Rw, Ow, t, j, sphere_offset, s)
            X[t, s, 0] = p0
            X[t, s, 1] = p1
            X[t, s, 2] = p2
            reach = sphere_radius[s] + eps
            # distances only while searching; the gradient of the primitive that wins (and of the
            # target) is computed once, and only where its potential is non-zero
            best = np.inf
            best_b = -1          # 0..nb-1: a box, nb..: a cylinder
            dtar = np.inf
            for b in range(nb):
                if box_near[j, b] > horizon:
                    continue
                # and the primitive's bounding sphere, tighter than the group bound for small ones
                dx = p0 - box_p[b, 0]
                dy = p1 - box_p[b, 1]
                dz = p2 - box_p[b, 2]
                lim = box_bound[b] + reach
                if dx * dx + dy * dy + dz * dz > lim * lim:
                    continue
                d = box_distance(box_R, box_p, box_half, b, p0, p1, p2)
                if d < best:
                    best, best_b = d, b
            for b in range(nc):
                if cyl_near[j, b] > horizon:
                    continue
                dx = p0 - cyl_p[b, 0]
                dy = p1 - cyl_p[b, 1]
                dz = p2 - cyl_p[b, 2]
                lim = cyl_bound[b] + reach
                if dx * dx + dy * dy + dz * dz > lim * lim:
                    continue
                d = cylinder_sdf(cyl_R, cyl_p, cyl_r, cyl_hh, b, p0, p1, p2)[0]
                if b == target_cyl:
                    dtar = d
                elif d < best:
                    best, best_b = d, nb + b
            c_scene, dc = _potential(best - sphere_radius[s], eps)
            c_tar, dct = _potential(dtar - sphere_radius[s], eps)
            if c_tar > 0.0 and sphere_allowed[s]:
                tau = t / (T - 1.0) if T > 1 else 1.0
                wt = min(max((1.0 - tau) / approach, 0.0), 1.0)
                c_tar *= wt
                dct *= wt
            gb0 = gb1 = gb2 = 0.0
            gt0 = gt1 = gt2 = 0.0
            if c_scene > 0.0:
                if best_b < nb:
                    _, gb0, gb1, gb2 = box_sdf(box_R, box_p, box_half, best_b, p0, p1, p2)
                else:
                    _, gb0, gb1, gb2 = cylinder_sdf(cyl_R, cyl_p, cyl_r, cyl_hh, best_b - nb, p0, p1, p2)
            if c_tar > 0.0:
                _, gt0, gt1, gt2 = cylinder_sdf(cyl_R, cyl_p, cyl_r, cyl_hh, target_cyl, p0, p1, p2)
            if c_scene == 0.0 and c_tar == 0.0:
                continue
            C[t, s] = c_scene + c_tar
            first[s] = min(first[s], t)
            last[s] = t
            G[t, s, 0] = dc * gb0 + dct * gt0
            G[t, s, 1] = dc * gb1 + dct * gt1
            G[t, s, 2] = dc * gb2 + dct * gt2
    # ---- arc-length weights w and unit tangents u where the forces below read them: two waypoints
    # either side of where a sphere costs something
    for s in range(S):
        if first[s] > last[s]:
            continue
        j = sphere_joint[s]
        for t in range(max(first[s] - 3, 0), min(last[s] + 4, T)):
            if np.isnan(X[t, s, 0]):
                X[t, s, 0], X[t, s, 1], X[t, s, 2] = sphere_center(Rw_all[t], Ow, t, j, sphere_offset, s)
        for t in range(max(first[s] - 2, 0), min(last[s] + 3, T)):
            a = max(t - 1, 0)
            b = min(t + 1, T - 1)
            e0 = X[b, s, 0] - X[a, s, 0]
            e1 = X[b, s, 1] - X[a, s, 1]
            e2 = X[b, s, 2] - X[a, s, 2]
            length = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            W[t, s] = 0.5 * length
            if length > TANGENT_EPS:
                inv = 1.0 / length
                U[t, s, 0] = e0 * inv
                U[t, s, 1] = e1 * inv
                U[t, s, 2] = e2 * inv
            else:
                U[t, s, 0] = 0.0
                U[t, s, 1] = 0.0
                U[t, s, 2] = 0.0
    # ---- cost, workspace forces and their projection onto the joints
    f = 0.0
    F = np.empty(3)
    Mj = np.empty((n, 3))   # Σ x × F below joint k
    Pj = np.empty((n, 3))   # Σ F below joint k
    n_active = 0
    active_spheres = np.empty(S, dtype=np.int64)
    for s in range(S):
        if first[s] <= last[s]:
            active_spheres[n_active] = s
            n_active += 1
    for t in range(T):
        for k in range(n):
            grad[t, k] = 0.0
            for i in range(3):
                Mj[k, i] = 0.0
                Pj[k, i] = 0.0
        active = False
        for a_idx in range(n_active):
            s = active_spheres[a_idx]
            if t < first[s] - 1 or t > last[s] + 1:
                continue
            c = C[t, s]
            # w ∇c, zero where c is (d > eps); G is stale there
            wg0 = wg1 = wg2 = 0.0
            if c > 0.0:
                wg0 = W[t, s] * G[t, s, 0]
                wg1 = W[t, s] * G[t, s, 1]
                wg2 = W[t, s] * G[t, s, 2]
            f += c * W[t, s]
            if t == 0:
                # s = 0 and s = 1 both have a(s) = 0
                c1 = C[1, s]
                if c == 0.0 and c1 == 0.0:
                    continue
                F[0] = wg0 - 0.5 * (c * U[0, s, 0] + c1 * U[1, s, 0])
                F[1] = wg1 - 0.5 * (c * U[0, s, 1] + c1 * U[1, s, 1])
                F[2] = wg2 - 0.5 * (c * U[0, s, 2] + c1 * U[1, s, 2])
            elif t == T - 1:
                # s = T-2 and s = T-1 both have b(s) = T-1
                c0 = C[T - 2, s]
                if c == 0.0 and c0 == 0.0:
                    continue
                F[0] = wg0 + 0.5 * (c0 * U[T - 2, s, 0] + c * U[t, s, 0])
                F[1] = wg1 + 0.5 * (c0 * U[T - 2, s, 1] + c * U[t, s, 1])
                F[2] = wg2 + 0.5 * (c0 * U[T - 2, s, 2] + c * U[t, s, 2])
            else:
                cm = C[t - 1, s]
                cp = C[t + 1, s]
                if c == 0.0 and cm == 0.0 and cp == 0.0:
                    continue
                dcost = 0.5 * (cp - cm)
                cbar = 0.5 * (cp + cm)
                wg = (wg0, wg1, wg2)
                for i in range(3):
                    ubar = 0.5 * (U[t + 1, s, i] + U[t - 1, s, i])
                    wkappa = 0.5 * (U[t + 1, s, i] - U[t - 1, s, i])
                    F[i] = wg[i] - dcost * ubar - cbar * wkappa
            j = sphere_joint[s]
            active = True
            x0, x1, x2 = X[t, s, 0], X[t, s, 1], X[t, s, 2]
            Mj[j, 0] += x1 * F[2] - x2 * F[1]
            Mj[j, 1] += x2 * F[0] - x0 * F[2]
            Mj[j, 2] += x0 * F[1] - x1 * F[0]
            for i in range(3):
                Pj[j, i] += F[i]
        if not active:
            continue
        for k in range(n - 1, -1, -1):
            o0, o1, o2 = Ow[t, k, 0], Ow[t, k, 1], Ow[t, k, 2]
            m0 = Mj[k, 0] - (o1 * Pj[k, 2] - o2 * Pj[k, 1])
            m1 = Mj[k, 1] - (o2 * Pj[k, 0] - o0 * Pj[k, 2])
            m2 = Mj[k, 2] - (o0 * Pj[k, 1] - o1 * Pj[k, 0])
            grad[t, k] = Zw[t, k, 0] * m0 + Zw[t, k, 1] * m1 + Zw[t, k, 2] * m2
            pk = parent[k]
            if pk >= 0:
                for i in range(3):
                    Mj[pk, i] += Mj[k, i]
                    Pj[pk, i] += Pj[k, i]
    return f


class FrozenObstacleCost:
    """``field(xi) -> (f_obs, grad)`` of the frozen kernel with the arguments of a
    :class:`~harness_plugins.optimizers.chomp_kernel.FastObstacleCost` (its ``args``)."""

    def __init__(self, fast):
        self.args = fast.args
        self.collision_clearance = fast.collision_clearance
        self._n_spheres = fast._n_spheres
        self._work = {}

    def __call__(self, xi):
        xi = np.ascontiguousarray(xi, dtype=np.float64)
        T, n = xi.shape
        if T not in self._work:
            self._work[T] = workspace(T, n, self._n_spheres)
        grad = np.empty_like(xi)
        f = obstacle_cost_and_gradient(xi, *self.args, grad, *self._work[T])
        return float(f), grad


cache_depends_on(globals(), _kernels, _arc_length)
