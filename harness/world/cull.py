"""Compiled broad phase of the python-fcl judge (:mod:`harness.world.collision`; issue 19 item 1).

The judge asks python-fcl only about waypoint-link-object triples the sphere model cannot prove
apart. The proofs are those of :class:`~harness.world.collision.CollisionChecker` (its docstrings
give the bounds); this module computes them for a whole trajectory in one compiled call each,
instead of numpy arrays over every (row, sphere, primitive) and every (row, sphere pair):

- :func:`link_frames` -- world poses of the collision links and centres of their grown spheres
  at every row (the kinematics of :mod:`harness.world.kernels`);
- :func:`scene_segments` -- which segments [ξ_t, ξ_t+1] no grown sphere can touch a primitive on;
- :func:`self_segments` -- which (segment, link pair) the link balls or the grown spheres clear,
  and for the rest how far the two hulls can move relative to each other along each segment;
- :func:`broad_phase` -- per row, which (primitive, link) and which link pairs are candidates.

Two shortcuts skip exact SDFs without changing any answer: a primitive lies at least
|x - c| - R from a point x (c, R its bounding sphere), and that lower bound is used in place of
the exact clearance wherever it already decides the test the exact value would decide (see
:func:`scene_segments`); a link pair whose balls (one around each link's grown spheres) are apart
has every grown sphere pair apart.

``cache=True`` as in every kernel; one array type per argument, so each function compiles once.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from harness.world import kernels as _kernels
from harness.world.kernels import box_distance, cache_depends_on, cylinder_sdf, forward_kinematics


@njit(cache=True, error_model="numpy")
def link_frames(Q, parent, placement, axis, link_joint, link_place, sphere_link, sphere_local, Rl, Pl, X):
    """Rotations ``Rl`` (T,L,3,3), positions ``Pl`` (T,L,3) of the collision links and world centres
    ``X`` (T,S,3) of the grown spheres at every row of ``Q`` (T,n).

    ``link_joint`` (L,) the chain joint each link is fixed to (-1: the base), ``link_place``
    (L,4,4) its placement in that joint's frame; ``sphere_link`` (S,), ``sphere_local`` (S,3) the
    spheres' links and centres in the link frames.
    """
    T, n = Q.shape
    L = link_joint.shape[0]
    S = sphere_link.shape[0]
    Rw = np.empty((n, 3, 3))
    Ow = np.empty((1, n, 3))
    Zw = np.empty((1, n, 3))
    for t in range(T):
        forward_kinematics(Q[t], parent, placement, axis, Rw, Ow, Zw, 0)
        for l in range(L):
            j = link_joint[l]
            for i in range(3):
                if j < 0:
                    for m in range(3):
                        Rl[t, l, i, m] = link_place[l, i, m]
                    Pl[t, l, i] = link_place[l, i, 3]
                else:
                    for m in range(3):
                        Rl[t, l, i, m] = (Rw[j, i, 0] * link_place[l, 0, m] + Rw[j, i, 1] * link_place[l, 1, m]
                                          + Rw[j, i, 2] * link_place[l, 2, m])
                    Pl[t, l, i] = (Rw[j, i, 0] * link_place[l, 0, 3] + Rw[j, i, 1] * link_place[l, 1, 3]
                                   + Rw[j, i, 2] * link_place[l, 2, 3] + Ow[0, j, i])
        for s in range(S):
            l = sphere_link[s]
            for i in range(3):
                X[t, s, i] = (Rl[t, l, i, 0] * sphere_local[s, 0] + Rl[t, l, i, 1] * sphere_local[s, 1]
                              + Rl[t, l, i, 2] * sphere_local[s, 2] + Pl[t, l, i])


@njit(cache=True, inline="always", error_model="numpy")
def _ball_gap(x0, x1, x2, c, b, radius):
    """|x - c[b]| - radius[b]: a lower bound on the distance of x from anything in that ball.

    Pasted into its callers (``inline="always"``): they call it on the read-only scene arrays and
    on the link balls they compute themselves (writable), which would otherwise be two compiled
    specialisations of a four-line function."""
    d0 = x0 - c[b, 0]
    d1 = x1 - c[b, 1]
    d2 = x2 - c[b, 2]
    return np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - radius[b]


@njit(cache=True, error_model="numpy")
def _sphere_pair_gap(X, t, i, j, bound_ij, q):
    """|X[t, i] - X[t, j]| - bound_ij[q]: the clearance of grown spheres i and j at row t."""
    e0 = X[t, i, 0] - X[t, j, 0]
    e1 = X[t, i, 1] - X[t, j, 1]
    e2 = X[t, i, 2] - X[t, j, 2]
    return np.sqrt(e0 * e0 + e1 * e1 + e2 * e2) - bound_ij[q]


@njit(cache=True, error_model="numpy")
def scene_segments(X, dq, motion_bound, bound, box_R, box_p, box_half, box_radius, cyl_R, cyl_p, cyl_r, cyl_hh,
                   cyl_radius, target, include_target, approach_segment, sphere_allowed, cleared):
    """``cleared`` (T-1,): no grown sphere can touch a primitive anywhere on segment t.

    The test of :meth:`CollisionChecker._uncleared_rows`: with c the clearance sdf - bound at both
    ends and D = Σ_k |Δq_k| ρ[k, s] how far the centre can travel, c_t > 0, c_t+1 > 0 and
    c_t + c_t+1 > D. Primitives are the boxes, then the cylinders; ``target`` is the target's index
    among them (-1: none), skipped altogether unless ``include_target`` and for ``sphere_allowed``
    spheres on ``approach_segment`` segments (allowed contact).

    Where the bounding-sphere bound lb = |x - c| - R - bound of a row exceeds D of both segments
    at that row, lb stands in for the exact clearance: then lb > 0 and lb + c' > D for any c' > 0,
    so each test comes out as it would with the exact value.
    """
    T, S = X.shape[0], X.shape[1]
    n = dq.shape[1]
    nb = box_half.shape[0]
    nc = cyl_r.shape[0]
    P = nb + nc
    travel = np.zeros((T + 1, S))      # travel[t + 1]: segment t; rows 0 and T: no segment
    for t in range(T - 1):
        for s in range(S):
            v = 0.0
            for k in range(n):
                v += dq[t, k] * motion_bound[k, s]
            travel[t + 1, s] = v
    clear = np.empty((T, P, S))
    for t in range(T):
        for s in range(S):
            reach = max(travel[t, s], travel[t + 1, s])
            x0, x1, x2 = X[t, s, 0], X[t, s, 1], X[t, s, 2]
            for b in range(nb):
                c = _ball_gap(x0, x1, x2, box_p, b, box_radius) - bound[s]
                if not c > reach:
                    c = box_distance(box_R, box_p, box_half, b, x0, x1, x2) - bound[s]
                clear[t, b, s] = c
            for b in range(nc):
                c = _ball_gap(x0, x1, x2, cyl_p, b, cyl_radius) - bound[s]
                if not c > reach:
                    c = cylinder_sdf(cyl_R, cyl_p, cyl_r, cyl_hh, b, x0, x1, x2)[0] - bound[s]
                clear[t, nb + b, s] = c
    for t in range(T - 1):
        ok = True
        for s in range(S):
            D = travel[t + 1, s]
            for p in range(P):
                if p == target and (not include_target or (approach_segment[t] and sphere_allowed[s])):
                    continue
                c0 = clear[t, p, s]
                c1 = clear[t + 1, p, s]
                if not (c0 > 0.0 and c1 > 0.0 and c0 + c1 > D):
                    ok = False
                    break
            if not ok:
                break
        cleared[t] = ok


@njit(cache=True, error_model="numpy")
def self_segments(Rl, Pl, X, dq, wanted, pair_a, pair_b, ball_local, ball_radius, ball_pair_reach, pair_start,
                  pair_end, si, sj, bound_ij, sphere_pair_reach, pair_joints, hull_reach, link_start, ok, moves):
    """Self-collision culling of the ``wanted`` (T-1,) segments (:meth:`CollisionChecker._self_pairs_cleared`).

    ``ok`` (T-1, pairs): the link pair cannot touch on the segment by its link balls (each link's
    grown spheres inside one ball) or by its grown sphere pairs, each with the relative-motion
    travel bound. For every pair that some wanted segment leaves doubtful, ``moves`` (T-1, pairs)
    gets, on every segment, how far any point of one hull can move relative to the other (the
    largest Σ_k |Δq_k| (ρ[k, s] + bound[s]) over each link's spheres, joints k that move the pair
    relative to each other only), for the hull-distance stage; elsewhere it is left alone. The
    spheres are grouped by link: link l's are ``link_start[l]:link_start[l + 1]``.
    """
    T = X.shape[0]
    n = dq.shape[1]
    L = ball_local.shape[0]
    NP = pair_a.shape[0]
    balls = np.empty((T, L, 3))
    for t in range(T):
        for l in range(L):
            for i in range(3):
                balls[t, l, i] = (Rl[t, l, i, 0] * ball_local[l, 0] + Rl[t, l, i, 1] * ball_local[l, 1]
                                  + Rl[t, l, i, 2] * ball_local[l, 2] + Pl[t, l, i])
    doubtful = np.zeros(NP, dtype=np.bool_)
    # a sphere pair's clearance at row t + 1, computed for segment t, is the next segment's at its
    # start: kept (the row it is of, its value) so each is computed once, not twice
    gap_row = np.full(si.shape[0], -1, dtype=np.int64)
    gap_val = np.empty(si.shape[0])
    for t in range(T - 1):
        if not wanted[t]:
            for p in range(NP):
                ok[t, p] = False
            continue
        for p in range(NP):
            a = pair_a[p]
            b = pair_b[p]
            g0 = _ball_gap(balls[t, a, 0], balls[t, a, 1], balls[t, a, 2], balls[t], b, ball_radius) - ball_radius[a]
            g1 = (_ball_gap(balls[t + 1, a, 0], balls[t + 1, a, 1], balls[t + 1, a, 2], balls[t + 1], b, ball_radius)
                  - ball_radius[a])
            D = 0.0
            for k in range(n):
                D += dq[t, k] * ball_pair_reach[p, k]
            if g0 > 0.0 and g1 > 0.0 and g0 + g1 > D:
                ok[t, p] = True
                continue
            good = True
            for q in range(pair_start[p], pair_end[p]):
                i = si[q]
                j = sj[q]
                h0 = gap_val[q] if gap_row[q] == t else _sphere_pair_gap(X, t, i, j, bound_ij, q)
                h1 = _sphere_pair_gap(X, t + 1, i, j, bound_ij, q)
                gap_row[q] = t + 1
                gap_val[q] = h1
                D = 0.0
                for k in range(n):
                    D += dq[t, k] * sphere_pair_reach[q, k]
                if not (h0 > 0.0 and h1 > 0.0 and h0 + h1 > D):
                    good = False
                    break
            ok[t, p] = good
            if not good:
                doubtful[p] = True
    for p in range(NP):
        if not doubtful[p]:
            continue
        for t in range(T - 1):
            total = 0.0
            for l in (pair_a[p], pair_b[p]):
                best = 0.0
                for s in range(link_start[l], link_start[l + 1]):
                    v = 0.0
                    for k in range(n):
                        v += dq[t, k] * pair_joints[p, k] * hull_reach[k, s]
                    best = max(best, v)
                total += best
            moves[t, p] = total


@njit(cache=True, error_model="numpy")
def broad_phase(X, bound, sphere_link, box_R, box_p, box_half, box_radius, cyl_R, cyl_p, cyl_r, cyl_hh, cyl_radius,
                prim_of, target, include_target, allow, allowed_links, Rl, Pl, ball_local, ball_radius, pair_a,
                pair_b, pair_start, pair_end, si, sj, bound_ij, self_collision, near_scene, near_self):
    """Candidates of every row of a batch (:meth:`CollisionChecker._broad`).

    ``near_scene`` (P,T,L): some grown sphere of link l reaches primitive p (rows in the scene's
    primitive order; ``prim_of`` maps the boxes, then the cylinders to it) -- never the target
    (primitive ``target``) unless ``include_target``, nor for ``allowed_links`` on rows with
    ``allow``. ``near_self`` (T, pairs), if ``self_collision``: some grown sphere pair of the link
    pair overlaps (only looked at when the pair's link balls overlap).
    """
    T, S = X.shape[0], X.shape[1]
    nb = box_half.shape[0]
    nc = cyl_r.shape[0]
    L = ball_local.shape[0]
    NP = pair_a.shape[0]
    near_scene[:] = False
    near_self[:] = False
    for t in range(T):
        for s in range(S):
            l = sphere_link[s]
            x0, x1, x2 = X[t, s, 0], X[t, s, 1], X[t, s, 2]
            for b in range(nb + nc):
                p = prim_of[b]
                if p == target and (not include_target or (allow[t] and allowed_links[l])):
                    continue
                if near_scene[p, t, l]:
                    continue
                if b < nb:
                    if _ball_gap(x0, x1, x2, box_p, b, box_radius) > bound[s]:
                        continue
                    d = box_distance(box_R, box_p, box_half, b, x0, x1, x2)
                else:
                    c = b - nb
                    if _ball_gap(x0, x1, x2, cyl_p, c, cyl_radius) > bound[s]:
                        continue
                    d = cylinder_sdf(cyl_R, cyl_p, cyl_r, cyl_hh, c, x0, x1, x2)[0]
                if d - bound[s] <= 0.0:
                    near_scene[p, t, l] = True
        if not self_collision:
            continue
        balls = np.empty((L, 3))
        for l in range(L):
            for i in range(3):
                balls[l, i] = (Rl[t, l, i, 0] * ball_local[l, 0] + Rl[t, l, i, 1] * ball_local[l, 1]
                               + Rl[t, l, i, 2] * ball_local[l, 2] + Pl[t, l, i])
        for p in range(NP):
            a = pair_a[p]
            if _ball_gap(balls[a, 0], balls[a, 1], balls[a, 2], balls, pair_b[p], ball_radius) > ball_radius[a]:
                continue
            for q in range(pair_start[p], pair_end[p]):
                i = si[q]
                j = sj[q]
                if _sphere_pair_gap(X, t, i, j, bound_ij, q) <= 0.0:
                    near_self[t, p] = True
                    break


# the kinematics and SDFs compiled into these kernels: their file keys the cache too
cache_depends_on(globals(), _kernels)
