"""Waypoint trajectories and the CHOMP smoothness prior (docs/design.md §5; Zucker et al., IJRR 2013, §II-A).

A trajectory is a (T, n) array ξ: row 0 is the fixed start, row T-1 the goal. Time runs over
[0, 1] with step ``dt = 1 / (T - 1)``, and the prior is the sum of squared velocities

    f_prior[ξ] = ½ Σ_i ‖(ξ[i+1] - ξ[i]) / dt‖² dt = ½ ‖K ξ_free + e‖²,

with ``K = D / √dt`` (D the first-difference matrix restricted to the free rows) and ``e`` the
contribution of the fixed endpoints. The 1/dt scaling makes f_prior independent of the number of
waypoints: the prior of a straight line is ½ ‖goal - start‖², the paper's first feature squared
(§3.1.1). ``A = Kᵀ K`` is the metric of the covariant update (paper eq. 2).

Fixed-goal CHOMP frees rows 1..T-2; Goal Set CHOMP also frees row T-1 (Dragan et al., ICRA 2011),
so the last row of K then has no right neighbour and A's last diagonal entry is 1/dt, not 2/dt.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


def straight_line(start: np.ndarray, goal: np.ndarray, n_waypoints: int) -> np.ndarray:
    """The (n_waypoints, n) straight line in configuration space from ``start`` to ``goal``."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    s = np.linspace(0.0, 1.0, n_waypoints)[:, None]
    return (1.0 - s) * start + s * goal


def resample(trajectory: np.ndarray, n_waypoints: int) -> np.ndarray:
    """Linear interpolation of a (T', n) trajectory at ``n_waypoints`` equally spaced times.

    Both trajectories are parametrised by normalised time in [0, 1], so the endpoints are kept
    exactly and a trajectory already of the right length is returned unchanged (as a copy).
    """
    traj = np.asarray(trajectory, dtype=float)
    if traj.ndim != 2 or traj.shape[0] < 2:
        raise ValueError(f"a trajectory needs shape (T, n) with T >= 2, got {traj.shape}")
    if traj.shape[0] == n_waypoints:
        return traj.copy()
    src = np.linspace(0.0, 1.0, traj.shape[0])
    dst = np.linspace(0.0, 1.0, n_waypoints)
    return np.stack([np.interp(dst, src, traj[:, j]) for j in range(traj.shape[1])], axis=1)


def attach_endpoints(trajectory: np.ndarray, start: np.ndarray, goal: np.ndarray | None = None) -> np.ndarray:
    """Deform ``trajectory`` so that it starts at ``start`` (and ends at ``goal`` if given).

    The offsets are blended in linearly over normalised time (start offset fading to zero at the
    end, goal offset growing from zero), so the shape of the given trajectory -- the part the
    nearest-neighbour baseline wants to transfer from another situation -- is kept while its
    endpoints become the problem's.
    """
    traj = np.array(trajectory, dtype=float)
    s = np.linspace(0.0, 1.0, traj.shape[0])[:, None]
    traj += (1.0 - s) * (np.asarray(start, dtype=float) - traj[0])
    if goal is not None:
        traj += s * (np.asarray(goal, dtype=float) - traj[-1])
    return traj


@dataclass(frozen=True)
class SmoothnessMetric:
    """K, A = KᵀK and A⁻¹ for ``n_waypoints`` waypoints (see the module docstring).

    Attributes
    ----------
    n_waypoints : int
        T, the number of rows of the full trajectory.
    free_goal : bool
        False: rows 1..T-2 are free (CHOMP). True: rows 1..T-1 are free (Goal Set CHOMP).
    K : (m, N) array
        Scaled first differences over the free rows (m = N + 1 for a fixed goal, N otherwise).
    A, A_inv : (N, N) arrays
        The metric and its inverse (A is tridiagonal and positive definite, so the inverse is
        computed once and cached per (T, free_goal); N = T-2 is at most a few hundred).
    """

    n_waypoints: int
    free_goal: bool
    K: np.ndarray
    A: np.ndarray
    A_inv: np.ndarray

    @property
    def dt(self) -> float:
        return 1.0 / (self.n_waypoints - 1)

    @property
    def free(self) -> slice:
        """The free rows of the full (T, n) trajectory."""
        return slice(1, self.n_waypoints if self.free_goal else self.n_waypoints - 1)

    def cost(self, xi: np.ndarray) -> float:
        """f_prior of the full (T, n) trajectory: ½ Σ ‖Δξ‖² / dt."""
        d = np.diff(xi, axis=0)
        return 0.5 * float(np.sum(d * d)) / self.dt

    def gradient(self, xi: np.ndarray) -> np.ndarray:
        """∇f_prior with respect to every row of ``xi``, (T, n) (rows that are fixed included).

        Restricted to the free rows this is ``A ξ_free + Kᵀ e``.
        """
        d = np.diff(xi, axis=0) / self.dt
        g = np.zeros_like(xi)
        g[:-1] -= d
        g[1:] += d
        return g

    def endpoint_term(self, start: np.ndarray, goal: np.ndarray | None) -> np.ndarray:
        """e, the fixed endpoints' contribution, so that ½‖Kξ_free + e‖² = f_prior. (m, n)."""
        n = len(start)
        e = np.zeros((self.K.shape[0], n))
        e[0] = -np.asarray(start, dtype=float) / np.sqrt(self.dt)
        if not self.free_goal:
            e[-1] = np.asarray(goal, dtype=float) / np.sqrt(self.dt)
        return e


@functools.lru_cache(maxsize=64)
def smoothness_metric(n_waypoints: int, free_goal: bool) -> SmoothnessMetric:
    """The cached :class:`SmoothnessMetric` for T = ``n_waypoints`` (T >= 3)."""
    if n_waypoints < 3:
        raise ValueError(f"n_waypoints must be at least 3, got {n_waypoints}")
    T = n_waypoints
    n_free = T - 1 if free_goal else T - 2
    n_diff = n_free if free_goal else n_free + 1
    D = np.zeros((n_diff, n_free))
    for r in range(n_diff):
        # difference r is ξ[r+1] - ξ[r] of the full trajectory; free column c is full row c+1
        if r < n_free:
            D[r, r] = 1.0
        if r >= 1:
            D[r, r - 1] = -1.0
    dt = 1.0 / (T - 1)
    K = D / np.sqrt(dt)
    A = K.T @ K
    A_inv = np.linalg.inv(A)
    A_inv = 0.5 * (A_inv + A_inv.T)
    for arr in (K, A, A_inv):
        arr.setflags(write=False)
    return SmoothnessMetric(T, free_goal, K, A, A_inv)


def via_point(start: np.ndarray, via: np.ndarray, goal: np.ndarray, n_waypoints: int) -> np.ndarray:
    """Two straight segments start -> via -> goal, equally timed (the paper's Fig. 3 construction:
    a trajectory that satisfies an attribute such as "above the fridge door")."""
    first = (n_waypoints + 1) // 2
    a = straight_line(start, via, first)
    b = straight_line(via, goal, n_waypoints - first + 1)
    return np.concatenate([a, b[1:]], axis=0)
