"""Fused numba kernel for CHOMP's obstacle cost and gradient (docs/design.md §5, §8).

One call does, for every waypoint of a (T, n) trajectory: forward kinematics of the serial revolute
chain (:class:`harness.world.robot.KinematicChain`), the body-sphere centres, the exact SDF of the
scene's boxes and capped cylinders (:class:`harness.world.scene.SceneArrays`) -- these three from
the shared kernels of :mod:`harness.world.kernels`, held to :mod:`harness.world.scene` and
pinocchio by the tests --, the three-piece potential of
:mod:`harness.world.potential`, the arc-length weights and the curvature term, and finally the
joint-space gradient. It returns exactly what :class:`~harness_plugins.optimizers.chomp_reference.
ReferenceObstacleCost` returns (tested to 1e-8 relative), only about two orders of magnitude faster.

Why it is fast:

- no Python per waypoint or sphere, and the big buffers are reused between calls;
- the kinematics (:func:`chain_poses`), the group and sphere centres, and the sweep from the tip
  to the base run joint by joint with the waypoints innermost, loops LLVM vectorises; each value
  is computed with the operations and in the order of the per-waypoint helpers, so the bits are
  those of :func:`~harness.world.kernels.forward_kinematics` and
  :func:`~harness.world.kernels.sphere_center` (tested, ``tests/optimizers/test_kernel_bits.py``);
- culling that never changes the result: a primitive is skipped for a sphere when it provably lies
  farther than ``eps`` from it (the SDF at the centre of the sphere's link group minus the sphere's
  offset from that centre, and the primitive's bounding sphere); a skipped primitive has zero
  potential, and the minimum over the others is the scene's minimum whenever the minimum matters
  (c > 0);
- a memo of clear placements across calls (:func:`clearance_memo`, docs/design.md §8): a sphere
  found more than ``eps + V`` from every primitive is not looked at again while its centre stays
  within V of where it was; along a descent that spares about two thirds of the spheres that are
  within reach of the scene but cost nothing;
- distances only while looking for a sphere's closest primitive; the gradient of the one that
  wins (and of the target) is evaluated once, and only where its potential is non-zero (about
  half of the SDFs evaluated are beyond ``eps``);
- the sphere Jacobians are never formed: with J_b's column k = z_k × (x_b - o_k) for the joints k
  that move sphere b, Σ_b J_bᵀ F_b has entry k = z_k · (Σ_b x_b × F_b - o_k × Σ_b F_b), the sums
  running over the spheres below joint k, which one sweep from the tip to the base accumulates.

The workspace force uses the κ form of :mod:`harness_plugins.optimizers.arc_length` at interior
waypoints, F_t = w_t ∇c_t - ½(c_{t+1} - c_{t-1}) ū_t - c̄_t w_t κ_t with w_t κ_t = ½(u_{t+1} - u_{t-1}),
which is algebraically the exact gradient of the discrete arc-length functional.
``cache=True`` keeps the compiled code on disk (``__pycache__``), so only the first process ever
pays the compile time; ``error_model="numpy"`` drops Python's division-by-zero checks (a zero
division gives inf/NaN, which the loop reports as ``diverged``).
"""

from __future__ import annotations

import functools

import numpy as np
from harness_plugins.optimizers import arc_length as _arc_length
from harness_plugins.optimizers.arc_length import TANGENT_EPS
from numba import njit

from harness.world import kernels as _kernels
from harness.world.contact import DEFAULT_APPROACH_FRACTION, allowed_sphere_mask, check_approach_fraction
from harness.world.kernels import box_distance, box_sdf, cache_depends_on, cylinder_sdf, read_only, sincos

# metres the clearance memo keeps below its bounds: far above the rounding of an SDF (~1e-16 m)
MEMO_MARGIN = 1e-9


def workspace(T: int, n: int, S: int) -> tuple[np.ndarray, ...]:
    """Scratch arrays of :func:`obstacle_cost_and_gradient` for T waypoints, n joints, S spheres:
    sphere centres X (S, 3, T), costs C (T, S), cost gradients G (T, S, 3), arc-length weights
    W (T, S), unit tangents U (T, S, 3), joint origins O and axes Z (n, 3, T), then the clearance
    memo V, P, Vg, Pg (:func:`clearance_memo`, empty).

    Allocated once per (T, n, S) and reused: fresh ~300 kB buffers on every call cost more than
    the kinematics (large allocations come back from the OS as new pages). X, O and Z keep the
    waypoints innermost, so the kinematics run over all waypoints of a joint in one vector loop.
    """
    return (np.empty((S, 3, T)), np.empty((T, S)), np.empty((T, S, 3)), np.empty((T, S)),
            np.empty((T, S, 3)), np.empty((n, 3, T)), np.empty((n, 3, T)), *clearance_memo(T, n, S))


def clearance_memo(T: int, n: int, S: int) -> tuple[np.ndarray, ...]:
    """The kernel's memo of clear placements: slack V (T, S) and centre P (T, S, 3) of the spheres,
    slack Vg (n, T) and centre Pg (n, 3, T) of the joints' sphere groups.

    ``V[t, s] > 0`` records that with its centre at ``P[t, s]`` sphere s at waypoint t was more
    than ``eps + V[t, s]`` from every primitive, the target included; ``Vg[k, t] > 0`` that joint
    k's group, centred at ``Pg[k, :, t]``, was more than ``eps + group radius + Vg[k, t]`` from
    every primitive. SDFs are 1-Lipschitz, so while a centre stays within its slack of where it was
    recorded the sphere still costs nothing (the group: none of its spheres does), and the kernel
    skips its primitives (the Verlet-list argument of molecular dynamics). Consecutive iterates of
    a descent move most spheres by far less than their slack. The memo stays valid for any
    trajectory, but only for one scene, robot and ``eps``: start it empty (slack ≤ 0) for each field.
    """
    return np.full((T, S), -1.0), np.empty((T, S, 3)), np.full((n, T), -1.0), np.empty((n, 3, T))


@njit(cache=True, inline="always", error_model="numpy")  # tiny: costs no compile time inlined
def _potential(d, eps):
    """CHOMP's potential c(d) and dc/dd (harness.world.potential), (0, 0) beyond ``eps``."""
    if d < 0.0:
        return -d + 0.5 * eps, -1.0
    if d <= eps:
        return (d - eps) * (d - eps) / (2.0 * eps), (d - eps) / eps
    return 0.0, 0.0


@njit(cache=True, inline="always", error_model="numpy")
def chain_poses(xi, parent, placement, axis, R, O, Z):
    """:func:`harness.world.kernels.forward_kinematics` at every waypoint of ``xi`` (T, n) at once.

    Writes the world rotation ``R`` (n, 3, 3, T), origin ``O`` (n, 3, T) and axis ``Z`` (n, 3, T)
    of every joint, waypoints innermost. Each entry is computed with the very operations, in the
    very order, of :func:`~harness.world.kernels.forward_kinematics` (the same bits, tested), but
    a joint's product runs over all waypoints in one loop that LLVM vectorises (IEEE addition and
    multiplication give the same bits in a vector lane as in a scalar register; no contraction
    into FMA without fastmath), where the per-waypoint chain walk could not.
    """
    T, n = xi.shape
    cos_q = np.empty((n, T))
    sin_q = np.empty((n, T))
    for k in range(n):
        # one libm sincos per joint angle (harness.world.kernels.sincos: the values of np.sin and
        # np.cos; left to itself LLVM vectorises this loop into separate sin and cos calls)
        for t in range(T):
            sin_q[k, t], cos_q[k, t] = sincos(xi[t, k])
    for k in range(n):
        j = parent[k]
        # M = R_parent @ placement rotation (kept in R[k] until the joint rotation is applied),
        # o = R_parent @ placement translation + o_parent
        for i in range(3):
            if j < 0:
                for m in range(3):
                    v = placement[k, i, m]
                    for t in range(T):
                        R[k, i, m, t] = v
                v = placement[k, i, 3]
                for t in range(T):
                    O[k, i, t] = v
            else:
                for m in range(3):
                    p0, p1, p2 = placement[k, 0, m], placement[k, 1, m], placement[k, 2, m]
                    for t in range(T):
                        R[k, i, m, t] = R[j, i, 0, t] * p0 + R[j, i, 1, t] * p1 + R[j, i, 2, t] * p2
                p0, p1, p2 = placement[k, 0, 3], placement[k, 1, 3], placement[k, 2, 3]
                for t in range(T):
                    O[k, i, t] = R[j, i, 0, t] * p0 + R[j, i, 1, t] * p1 + R[j, i, 2, t] * p2 + O[j, i, t]
        a0, a1, a2 = axis[k, 0], axis[k, 1], axis[k, 2]
        if a0 == 0.0 and a1 == 0.0:
            # the usual case (URDF revolute joints about their z axis): R = M Rz(±q), z = ±M e_z
            for i in range(3):
                for t in range(T):
                    ct = cos_q[k, t]
                    st = sin_q[k, t] * a2
                    m0, m1 = R[k, i, 0, t], R[k, i, 1, t]
                    R[k, i, 0, t] = m0 * ct + m1 * st
                    R[k, i, 1, t] = m1 * ct - m0 * st
                    Z[k, i, t] = R[k, i, 2, t] * a2
            continue
        for t in range(T):
            ct = cos_q[k, t]
            st = sin_q[k, t]
            vt = 1.0 - ct
            # Rodrigues: rotation by q about the joint axis, in the joint frame
            r00 = ct + a0 * a0 * vt
            r01 = a0 * a1 * vt - a2 * st
            r02 = a0 * a2 * vt + a1 * st
            r10 = a1 * a0 * vt + a2 * st
            r11 = ct + a1 * a1 * vt
            r12 = a1 * a2 * vt - a0 * st
            r20 = a2 * a0 * vt - a1 * st
            r21 = a2 * a1 * vt + a0 * st
            r22 = ct + a2 * a2 * vt
            for i in range(3):
                m0, m1, m2 = R[k, i, 0, t], R[k, i, 1, t], R[k, i, 2, t]
                R[k, i, 0, t] = m0 * r00 + m1 * r10 + m2 * r20
                R[k, i, 1, t] = m0 * r01 + m1 * r11 + m2 * r21
                R[k, i, 2, t] = m0 * r02 + m1 * r12 + m2 * r22
                Z[k, i, t] = m0 * a0 + m1 * a1 + m2 * a2


@njit(cache=True, error_model="numpy")
def obstacle_cost_and_gradient(
    xi, parent, placement, axis, sphere_joint, sphere_offset, sphere_radius,
    group_center, group_radius, sphere_reach,
    box_R, box_p, box_half, box_bound, cyl_R, cyl_p, cyl_r, cyl_hh, cyl_bound, eps,
    target_cyl, sphere_allowed, approach, grad,
    X, C, G, W, U, Ow, Zw, V, P, Vg, Pg,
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
    :func:`workspace` (any contents); ``V, P, Vg, Pg`` its memo of clear placements
    (:func:`clearance_memo`), read and updated here.
    """
    T, n = xi.shape
    S = sphere_radius.shape[0]
    nb = box_half.shape[0]
    nc = cyl_r.shape[0]
    # ---- kinematics of every waypoint, then every group centre and sphere centre, each over all
    # waypoints in one vector loop (the same operations and order as sphere_center)
    Rw = np.empty((n, 3, 3, T))
    chain_poses(xi, parent, placement, axis, Rw, Ow, Zw)
    centre = np.empty((n, 3, T))
    for k in range(n):
        g0, g1, g2 = group_center[k, 0], group_center[k, 1], group_center[k, 2]
        for i in range(3):
            for t in range(T):
                centre[k, i, t] = Rw[k, i, 0, t] * g0 + Rw[k, i, 1, t] * g1 + Rw[k, i, 2, t] * g2 + Ow[k, i, t]
    for s in range(S):
        j = sphere_joint[s]
        if j < 0:
            # fixed to the base: it never moves, so its arc-length weight and cost are zero
            continue
        f0, f1, f2 = sphere_offset[s, 0], sphere_offset[s, 1], sphere_offset[s, 2]
        for i in range(3):
            for t in range(T):
                X[s, i, t] = Rw[j, i, 0, t] * f0 + Rw[j, i, 1, t] * f1 + Rw[j, i, 2, t] * f2 + Ow[j, i, t]
    # ---- distance of each primitive from joint k's sphere group at every waypoint: the SDF at the
    # group's centre (the SDF is 1-Lipschitz, so a sphere ρ from the centre is at least
    # sdf(centre) - ρ from the primitive). Kept as computed, also beyond the group's reach: the
    # clearance memo takes its bounds from these distances
    near = np.empty((n, nb + nc, T))
    group_closest = np.empty((n, T))
    for k in range(n):
        reach = group_radius[k] + eps
        # the whole group still within its slack of a clear placement at every waypoint: nothing
        # of it is looked at below (its distances are not read)
        clear = True
        for t in range(T):
            slack = Vg[k, t]
            m0 = centre[k, 0, t] - Pg[k, 0, t]
            m1 = centre[k, 1, t] - Pg[k, 1, t]
            m2 = centre[k, 2, t] - Pg[k, 2, t]
            if not (slack > 0.0 and m0 * m0 + m1 * m1 + m2 * m2 < slack * slack):
                clear = False
                break
        if clear:
            for t in range(T):
                group_closest[k, t] = np.inf
            continue
        for b in range(nb):
            for t in range(T):
                near[k, b, t] = box_distance(box_R, box_p, box_half, b, centre[k, 0, t], centre[k, 1, t],
                                             centre[k, 2, t])
        for b in range(nc):
            for t in range(T):
                near[k, nb + b, t] = cylinder_sdf(cyl_R, cyl_p, cyl_r, cyl_hh, b, centre[k, 0, t], centre[k, 1, t],
                                                  centre[k, 2, t])[0]
        for t in range(T):
            closest = np.inf
            for b in range(nb + nc):
                closest = min(closest, near[k, b, t])
            group_closest[k, t] = closest
            Vg[k, t] = closest - reach - MEMO_MARGIN
            for i in range(3):
                Pg[k, i, t] = centre[k, i, t]
    # waypoints where sphere s costs something lie in [first[s], last[s]] (empty: first > last)
    first = np.full(S, T, dtype=np.int64)
    last = np.full(S, -1, dtype=np.int64)
    # the (t, s) with c > 0 in the order f sums them (waypoints, then spheres), as t * S + s
    costly = np.empty(T * S, dtype=np.int64)
    n_costly = 0
    # ---- distances and potentials
    for t in range(T):
        for s in range(S):
            # G[t, s] is only read where C[t, s] > 0, so it is not cleared
            C[t, s] = 0.0
            j = sphere_joint[s]
            if j < 0:
                continue
            # sdf(group centre) - ρ_s - r_s > eps: out of reach of every primitive
            horizon = eps + sphere_reach[s]
            if group_closest[j, t] > horizon:
                continue
            p0 = X[s, 0, t]
            p1 = X[s, 1, t]
            p2 = X[s, 2, t]
            # still within its slack of a placement where it was clear of everything: c = 0
            slack = V[t, s]
            if slack > 0.0:
                m0 = p0 - P[t, s, 0]
                m1 = p1 - P[t, s, 1]
                m2 = p2 - P[t, s, 2]
                if m0 * m0 + m1 * m1 + m2 * m2 < slack * slack:
                    continue
            reach = sphere_radius[s] + eps
            # distances only while searching; the gradient of the primitive that wins (and of the
            # target) is computed once, and only where its potential is non-zero. ``slack`` becomes
            # the least margin beyond eps that any primitive keeps from the sphere (a lower bound
            # wherever a cull spared the distance)
            slack = np.inf
            best = np.inf
            best_b = -1          # 0..nb-1: a box, nb..: a cylinder
            dtar = np.inf
            for b in range(nb):
                if near[j, b, t] > horizon:
                    slack = min(slack, near[j, b, t] - horizon)
                    continue
                # and the primitive's bounding sphere, tighter than the group bound for small ones
                dx = p0 - box_p[b, 0]
                dy = p1 - box_p[b, 1]
                dz = p2 - box_p[b, 2]
                lim = box_bound[b] + reach
                r2 = dx * dx + dy * dy + dz * dz
                if r2 > lim * lim:
                    slack = min(slack, np.sqrt(r2) - lim)
                    continue
                d = box_distance(box_R, box_p, box_half, b, p0, p1, p2)
                slack = min(slack, d - reach)
                if d < best:
                    best, best_b = d, b
            for b in range(nc):
                if near[j, nb + b, t] > horizon:
                    slack = min(slack, near[j, nb + b, t] - horizon)
                    continue
                dx = p0 - cyl_p[b, 0]
                dy = p1 - cyl_p[b, 1]
                dz = p2 - cyl_p[b, 2]
                lim = cyl_bound[b] + reach
                r2 = dx * dx + dy * dy + dz * dz
                if r2 > lim * lim:
                    slack = min(slack, np.sqrt(r2) - lim)
                    continue
                d = cylinder_sdf(cyl_R, cyl_p, cyl_r, cyl_hh, b, p0, p1, p2)[0]
                slack = min(slack, d - reach)
                if b == target_cyl:
                    dtar = d
                elif d < best:
                    best, best_b = d, nb + b
            # a nanometre below the bound covers the rounding of the distances it came from
            V[t, s] = slack - MEMO_MARGIN
            P[t, s, 0] = p0
            P[t, s, 1] = p1
            P[t, s, 2] = p2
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
            costly[n_costly] = t * S + s
            n_costly += 1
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
        for t in range(max(first[s] - 2, 0), min(last[s] + 3, T)):
            a = max(t - 1, 0)
            b = min(t + 1, T - 1)
            e0 = X[s, 0, b] - X[s, 0, a]
            e1 = X[s, 1, b] - X[s, 1, a]
            e2 = X[s, 2, b] - X[s, 2, a]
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
    # ---- cost: Σ c w over the (t, s) with c > 0, waypoint by waypoint (the terms with c = 0 add
    # +0.0 to a sum that is ≥ +0.0, which changes no bit)
    f = 0.0
    for a_idx in range(n_costly):
        ts = costly[a_idx]
        t = ts // S
        s = ts - t * S
        f += C[t, s] * W[t, s]
    # ---- workspace forces and their projection onto the joints, sphere by sphere into per-waypoint
    # sums Mj (Σ x × F below joint k) and Pj (Σ F below joint k): each (joint, waypoint) sum still
    # receives its spheres in ascending order, as a waypoint-by-waypoint loop adds them, so the
    # bits are the same; the sweep from the tip to the base then runs over all waypoints at once
    Mj = np.zeros((n, 3, T))
    Pj = np.zeros((n, 3, T))
    pushed = np.zeros(T, dtype=np.bool_)   # waypoints where some force reaches the joints
    F = np.empty(3)
    for s in range(S):
        if first[s] > last[s]:
            continue
        j = sphere_joint[s]
        for t in range(max(first[s] - 1, 0), min(last[s] + 2, T)):
            c = C[t, s]
            # w ∇c, zero where c is (d > eps); G is stale there
            wg0 = wg1 = wg2 = 0.0
            if c > 0.0:
                wg0 = W[t, s] * G[t, s, 0]
                wg1 = W[t, s] * G[t, s, 1]
                wg2 = W[t, s] * G[t, s, 2]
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
            pushed[t] = True
            x0, x1, x2 = X[s, 0, t], X[s, 1, t], X[s, 2, t]
            Mj[j, 0, t] += x1 * F[2] - x2 * F[1]
            Mj[j, 1, t] += x2 * F[0] - x0 * F[2]
            Mj[j, 2, t] += x0 * F[1] - x1 * F[0]
            for i in range(3):
                Pj[j, i, t] += F[i]
    for k in range(n - 1, -1, -1):
        for t in range(T):
            o0, o1, o2 = Ow[k, 0, t], Ow[k, 1, t], Ow[k, 2, t]
            m0 = Mj[k, 0, t] - (o1 * Pj[k, 2, t] - o2 * Pj[k, 1, t])
            m1 = Mj[k, 1, t] - (o2 * Pj[k, 0, t] - o0 * Pj[k, 2, t])
            m2 = Mj[k, 2, t] - (o0 * Pj[k, 1, t] - o1 * Pj[k, 0, t])
            g = Zw[k, 0, t] * m0 + Zw[k, 1, t] * m1 + Zw[k, 2, t] * m2
            # where nothing pushes, the gradient is +0.0 (the sweep of zeros could give -0.0)
            grad[t, k] = g if pushed[t] else 0.0
        pk = parent[k]
        if pk >= 0:
            for i in range(3):
                for t in range(T):
                    Mj[pk, i, t] += Mj[k, i, t]
                    Pj[pk, i, t] += Pj[k, i, t]
    return f


def sphere_groups(chain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bounding sphere (centre in the joint frame (n,3), radius (n,)) of the spheres of each joint,
    and every sphere's reach from its group's centre (distance + radius, (S,)).

    The centre is the mean of the sphere centres; joints without spheres get radius -inf, so
    nothing is ever near them.
    """
    n = len(chain.parent)
    center = np.zeros((n, 3))
    radius = np.full(n, -np.inf)
    for k in range(n):
        mine = chain.sphere_joint == k
        if np.any(mine):
            center[k] = chain.sphere_offset[mine].mean(axis=0)
            radius[k] = np.max(np.linalg.norm(chain.sphere_offset[mine] - center[k], axis=1)
                               + chain.sphere_radius[mine])
    reach = np.zeros(len(chain.sphere_joint))
    for s, k in enumerate(chain.sphere_joint):
        if k >= 0:
            reach[s] = np.linalg.norm(chain.sphere_offset[s] - center[k]) + chain.sphere_radius[s]
    return center, radius, reach


@functools.lru_cache(maxsize=32)
def kernel_arguments(robot, scene, collision_clearance: float, include_target: bool,
                     approach_fraction: float = DEFAULT_APPROACH_FRACTION) -> tuple:
    """The arguments of :func:`obstacle_cost_and_gradient` after ``xi`` for one robot and scene.

    Cached: a situation's goals share them, and building them (bounds) costs more than a few
    kernel calls; the robot's part (:func:`chain_arguments`, :func:`sphere_arguments`) is built
    once per robot. The arrays are read-only.
    """
    arr = scene.arrays(include_target)
    # Scene.arrays packs (table, target, *obstacles): the target is the first cylinder
    target_cyl = 0 if include_target else -1
    return (
        *chain_arguments(robot), *sphere_arguments(robot),
        *map(read_only, (
            arr.box_rotation, arr.box_position, arr.box_half, np.linalg.norm(arr.box_half, axis=1),
            arr.cyl_rotation, arr.cyl_position, arr.cyl_radius, arr.cyl_half_height,
            np.hypot(arr.cyl_radius, arr.cyl_half_height),
        )),
        float(collision_clearance),
        int(target_cyl), read_only(allowed_sphere_mask(robot), np.bool_),
        float(check_approach_fraction(approach_fraction)),
    )


@functools.lru_cache(maxsize=8)
def sphere_arguments(robot) -> tuple[np.ndarray, ...]:
    """The body spheres' arguments of the kernel (joint, offset, radius, then :func:`sphere_groups`),
    read-only, once per robot: the groups' Python loop cost ~0.3 ms for each new situation's field."""
    chain = robot.chain
    return (read_only(chain.sphere_joint, np.int64),
            *map(read_only, (chain.sphere_offset, chain.sphere_radius, *sphere_groups(chain))))


@functools.lru_cache(maxsize=8)
def chain_arguments(robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The chain's (parent, placement, axis) as the read-only arrays every kernel receives (one
    array type everywhere, so numba compiles each function once)."""
    chain = robot.chain
    if np.any(chain.parent >= np.arange(len(chain.parent))):
        raise ValueError("the kernel needs joints ordered so that every parent precedes its children")
    return read_only(chain.parent, np.int64), read_only(chain.placement), read_only(chain.axis)


class FastObstacleCost:
    """The kernel bound to one robot and scene: ``field(xi) -> (f_obs, grad)`` like the reference.

    Parameters
    ----------
    robot : harness.world.robot.Robot
    scene : harness.world.scene.Scene
    collision_clearance : float
        ε of the obstacle potential, metres.
    include_target : bool
        Whether the target bottle is an obstacle.
    approach_fraction : float
        a of the allowed-contact rule (:mod:`harness.world.contact`).
    """

    def __init__(self, robot, scene, collision_clearance: float, include_target: bool = True,
                 approach_fraction: float = DEFAULT_APPROACH_FRACTION):
        self.collision_clearance = float(collision_clearance)
        self.args = kernel_arguments(robot, scene, self.collision_clearance, include_target,
                                     float(approach_fraction))
        """The kernel's arguments after ``xi`` (chain, sphere groups, scene, eps), for fused callers."""
        self._n_spheres = len(robot.chain.sphere_radius)
        self._work: dict[int, tuple[np.ndarray, ...]] = {}

    def __call__(self, xi: np.ndarray) -> tuple[float, np.ndarray]:
        xi = np.ascontiguousarray(xi, dtype=np.float64)
        T, n = xi.shape
        if T not in self._work:
            self._work[T] = workspace(T, n, self._n_spheres)
        grad = np.empty_like(xi)
        f = obstacle_cost_and_gradient(xi, *self.args, grad, *self._work[T])
        return float(f), grad


# the obstacle kernel's cache is stale when the helpers it compiles in change (TANGENT_EPS included)
cache_depends_on(globals(), _kernels, _arc_length)
