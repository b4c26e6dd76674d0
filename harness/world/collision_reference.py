"""The numpy broad phase and segment culling of the python-fcl judge, as they were before
:mod:`harness.world.cull` compiled them (issue 19 item 1): the plain reference the tests and
``benchmarks/test_collision_check_bench.py`` hold the compiled path to.

:class:`ReferenceCollisionChecker` is a :class:`~harness.world.collision.CollisionChecker` whose
candidate selection (:meth:`_broad`) and trajectory culling (:meth:`_uncleared_rows`) are the
vectorised numpy versions; the narrow phase (python-fcl) and every query are shared, so both give
the same verdicts whenever both bounds are sound.
"""

from __future__ import annotations

import fcl
import numpy as np

from harness.world.collision import CollisionChecker, _densified
from harness.world.contact import in_approach


class ReferenceCollisionChecker(CollisionChecker):
    """:class:`CollisionChecker` with the numpy broad phase and culling (same parameters)."""

    def _broad(self, Q, include_target: bool, self_collision: bool, allow_target_contact=False):
        """Link poses and candidate pairs for rows of Q: scene (P,T,L) and self (T,pairs).

        ``allow_target_contact`` (bool, or (T,) bool per row): rows where the allowed links' contact
        with the target is no collision, so those pairs are never candidates."""
        g = self.geometry
        R, P = g.poses(Q)
        centers = g.sphere_centers(R, P)                                  # (T,S,3)
        T, S = centers.shape[:2]
        clear = self._prim_distances(centers.reshape(-1, 3)).reshape(-1, T, S) - g.sphere_bound
        near_scene = np.minimum.reduceat(clear, g.link_start, axis=2) <= 0.0      # (P,T,L)
        if not include_target:
            near_scene[self._target] = False
        allow = np.broadcast_to(np.asarray(allow_target_contact, dtype=bool), (T,))
        if allow.any() and g.allowed_links.any():
            near_scene[self._target][np.ix_(allow, g.allowed_links)] = False
        near_self = np.zeros((T, len(self._pairs)), dtype=bool)
        if self_collision and len(self._si):
            diff = centers[:, self._si] - centers[:, self._sj]
            gap = np.sqrt(np.einsum("tki,tki->tk", diff, diff)) - self._bound_ij      # (T, sphere pairs)
            near_self = np.minimum.reduceat(gap, self._pair_start, axis=1) <= 0.0
        return R, P, near_scene, near_self

    def _uncleared_rows(self, trajectory, max_step: float, include_target: bool, self_collision: bool,
                        approach_fraction: float | None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`CollisionChecker._uncleared_rows` (its contract and proof) in numpy, the
        reference the compiled broad phase is tested against."""
        g = self.geometry
        traj = np.atleast_2d(np.asarray(trajectory, dtype=float))
        if max_step <= 0:
            raise ValueError("max_step must be positive")
        n_seg = len(traj) - 1
        if n_seg < 1:
            return traj.copy(), np.ones(len(traj))
        R, P = g.poses(traj)
        centers = g.sphere_centers(R, P)                                            # (T,S,3)
        T, S = centers.shape[:2]
        clear = self._prim_distances(centers.reshape(-1, 3)).reshape(-1, T, S) - g.sphere_bound  # (P,T,S)
        travel = np.abs(np.diff(traj, axis=0)) @ g.motion_bound                     # (T-1,S)
        ok = ((clear[:, :-1] > 0) & (clear[:, 1:] > 0) & (clear[:, :-1] + clear[:, 1:] > travel[None]))
        if not include_target:
            ok[self._target] = True
        if approach_fraction is not None:
            tau_w = np.arange(T) / n_seg
            both = in_approach(tau_w[:-1], approach_fraction) & in_approach(tau_w[1:], approach_fraction)
            allowed_spheres = g.allowed_links[g.sphere_link]
            ok[self._target][np.ix_(both, allowed_spheres)] = True
        cleared = ok.all(axis=(0, 2))                                               # (T-1,)
        if self_collision and len(self._si):
            cleared &= self._self_pairs_cleared(traj, R, P, centers, cleared)
        return _densified(traj, max_step, np.nonzero(~cleared)[0])

    def _self_pairs_cleared(self, traj, R, P, centers, wanted) -> np.ndarray:
        """(T-1,) whether no self-collision pair can touch anywhere on each segment.

        First by the grown spheres as for the scene; a link pair whose grown spheres overlap
        (links next to each other at the wrist do in every configuration) is then cleared by the
        exact distance of its two hulls at the segment's ends (python-fcl), against how far any
        point of either hull can travel (a hull point lies in one of its link's grown spheres, so
        it is at most ρ + bound from each joint's origin). Before the spheres each link pair is
        tried as two balls around its links' grown spheres. ``wanted`` (T-1,) marks the segments
        still worth clearing (the scene test cleared them); hull distances are computed only there."""
        g = self.geometry
        dq = np.abs(np.diff(traj, axis=0))                                                  # (T-1, n)
        # coarse: one ball per link, relative motion only
        balls = np.einsum("tlij,lj->tli", R, g.link_ball_local) + P                        # (T, L, 3)
        a, b = self._pair_index[:, 0], self._pair_index[:, 1]
        ball_gap = (np.linalg.norm(balls[:, a] - balls[:, b], axis=2)
                    - g.link_ball_radius[a] - g.link_ball_radius[b])                        # (T, link pairs)
        ball_travel = dq @ self._ball_pair_reach.T                                          # (T-1, link pairs)
        ok_pairs = (ball_gap[:-1] > 0) & (ball_gap[1:] > 0) & (ball_gap[:-1] + ball_gap[1:] > ball_travel)
        # fine: the grown spheres of the link pairs the balls do not clear
        close = np.nonzero(~ok_pairs.all(axis=0))[0]
        if len(close):
            sel = np.concatenate([np.arange(self._pair_start[n], self._pair_end[n]) for n in close])
            diff = centers[:, self._si[sel]] - centers[:, self._sj[sel]]
            gap = np.sqrt(np.einsum("tki,tki->tk", diff, diff)) - self._bound_ij[sel]
            pair_travel = dq @ self._sphere_pair_reach[sel].T
            ok = (gap[:-1] > 0) & (gap[1:] > 0) & (gap[:-1] + gap[1:] > pair_travel)
            starts = np.concatenate([[0], np.cumsum([self._pair_end[n] - self._pair_start[n] for n in close])[:-1]])
            ok_pairs[:, close] |= np.logical_and.reduceat(ok, starts, axis=1)
        doubtful = np.nonzero(~ok_pairs.all(axis=0))[0]
        if len(doubtful):
            hull_reach = g.motion_bound + g.sphere_bound[None, :]                          # (n, S)
            req = fcl.DistanceRequest()
            for n in doubtful:
                i, j = self._pairs[n]
                rel = dq * self._pair_joints[n]
                reach_i = rel @ hull_reach[:, g.sphere_link == i]                         # (T-1, S_i)
                reach_j = rel @ hull_reach[:, g.sphere_link == j]
                moves = reach_i.max(axis=1) + reach_j.max(axis=1)
                # hull distances only where they can still clear a segment the scene test cleared
                todo = wanted & ~ok_pairs[:, n]
                dist = np.full(len(traj), -np.inf)
                for t in np.nonzero(np.append(todo, False) | np.insert(todo, 0, False))[0]:
                    g.place(R[t], P[t], (i, j))
                    dist[t] = fcl.distance(g.objects[i], g.objects[j], req, fcl.DistanceResult())
                ok_pairs[:, n] |= (dist[:-1] > 0) & (dist[1:] > 0) & (dist[:-1] + dist[1:] > moves)
        return ok_pairs.all(axis=1)
