"""The covariant descent loop compiled with numba around the obstacle kernel (docs/design.md §8).

Same algorithm, same order of operations as :func:`~harness_plugins.optimizers.covariant.
covariant_descent` with :func:`~harness_plugins.optimizers.covariant.chomp_step` (fixed goal) or
:func:`~harness_plugins.optimizers.goalset_chomp.projected_step` (goal set), so a whole run is one
compiled call and costs little more than its kernel evaluations. Two things differ in how, not in
what, they compute:

- A⁻¹ ∇U comes from the banded Cholesky factor of the tridiagonal A (O(T n) instead of the dense
  O(T² n) product with A⁻¹);
- h and C of the grasp region are computed from the kinematic chain's grasp frame with the formulas
  of :class:`harness.world.goalset.GraspRegion` (h = [p - c; z·e_z; y·e_z]); :func:`grasp_matches`
  checks them against the region's own methods before a run uses them.

Tests compare this loop with the Python one (trajectories to 1e-8 relative).
"""

from __future__ import annotations

import functools

import numpy as np
from harness_plugins.optimizers import arc_length as _arc_length
from harness_plugins.optimizers import chomp_kernel as _chomp_kernel
from harness_plugins.optimizers.chomp_kernel import chain_arguments, obstacle_cost_and_gradient
from harness_plugins.optimizers.trajectory import smoothness_metric
from numba import njit

from harness.world import kernels as _kernels
from harness.world.kernels import cache_depends_on, forward_kinematics, frame_pose

CONVERGED, MAX_ITERATIONS, DIVERGED = 0, 1, 2
# |h| the loop must reach before it may declare convergence (Goal Set CHOMP's final projection
# does the rest)
FEASIBLE_TOL = 1e-3
STATUS_NAMES = {CONVERGED: "converged", MAX_ITERATIONS: "max_iterations", DIVERGED: "diverged"}


def tridiagonal_cholesky(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal l (N,) and subdiagonal m (N,) (m[0] unused) of the Cholesky factor of tridiagonal A."""
    N = A.shape[0]
    l = np.empty(N)
    m = np.zeros(N)
    l[0] = np.sqrt(A[0, 0])
    for i in range(1, N):
        m[i] = A[i, i - 1] / l[i - 1]
        l[i] = np.sqrt(A[i, i] - m[i] ** 2)
    return l, m


@njit(cache=True, error_model="numpy")
def _cholesky_solve(l, m, b, out):
    """out = A⁻¹ b for A = L Lᵀ with L bidiagonal (diag l, subdiag m); b, out (N, n).

    Substitution runs along the rows with the n columns innermost: the columns' recurrences are
    independent, so they overlap in the pipeline instead of waiting on each other's divisions.
    """
    N, n = b.shape
    for j in range(n):
        out[0, j] = b[0, j] / l[0]
    for i in range(1, N):
        for j in range(n):
            out[i, j] = (b[i, j] - m[i] * out[i - 1, j]) / l[i]
    for j in range(n):
        out[N - 1, j] = out[N - 1, j] / l[N - 1]
    for i in range(N - 2, -1, -1):
        for j in range(n):
            out[i, j] = (out[i, j] - m[i + 1] * out[i + 1, j]) / l[i]


@njit(cache=True, error_model="numpy")
def grasp_residual_jacobian(q, parent, placement, axis, grasp_joint, grasp_placement, center, h, C):
    """h(q) (5,) and C = ∂h/∂q (5, n) of the side-grasp region (see the module docstring)."""
    n = q.shape[0]
    Rw = np.empty((n, 3, 3))
    Ow = np.empty((1, n, 3))
    Zw = np.empty((1, n, 3))
    forward_kinematics(q, parent, placement, axis, Rw, Ow, Zw, 0)
    j = grasp_joint
    R = np.empty((3, 3))
    p = np.empty(3)
    frame_pose(Rw, Ow, 0, j, grasp_placement, R, p)
    for i in range(3):
        h[i] = p[i] - center[i]
    h[3] = R[2, 2]
    h[4] = R[2, 1]
    # a x e_z = (a1, -a0, 0) for the approach axis z = R[:, 2] and the finger axis y = R[:, 1]
    za0, za1 = R[1, 2], -R[0, 2]
    ya0, ya1 = R[1, 1], -R[0, 1]
    for k in range(n):
        for r in range(5):
            C[r, k] = 0.0
    k = j
    while k >= 0:
        z0, z1, z2 = Zw[0, k, 0], Zw[0, k, 1], Zw[0, k, 2]
        d0, d1, d2 = p[0] - Ow[0, k, 0], p[1] - Ow[0, k, 1], p[2] - Ow[0, k, 2]
        C[0, k] = z1 * d2 - z2 * d1
        C[1, k] = z2 * d0 - z0 * d2
        C[2, k] = z0 * d1 - z1 * d0
        C[3, k] = za0 * z0 + za1 * z1
        C[4, k] = ya0 * z0 + ya1 * z1
        k = parent[k]


@njit(cache=True, error_model="numpy")
def _cholesky_solve_small(M, B):
    """Solve (M + ridge I) X = B in place of B for small symmetric positive semi-definite M
    (the ridge of goalset_chomp._solve_psd keeps it finite at singular configurations)."""
    m = M.shape[0]
    tr = 0.0
    for i in range(m):
        tr += M[i, i]
    ridge = 1e-10 * max(tr / m, 1e-12)
    L = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            v = M[i, j] + (ridge if i == j else 0.0)
            for k in range(j):
                v -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(max(v, 1e-300))
            else:
                L[i, j] = v / L[j, j]
    for c in range(B.shape[1]):
        for i in range(m):
            v = B[i, c]
            for k in range(i):
                v -= L[i, k] * B[k, c]
            B[i, c] = v / L[i, i]
        for i in range(m - 1, -1, -1):
            v = B[i, c]
            for k in range(i + 1, m):
                v -= L[k, i] * B[k, c]
            B[i, c] = v / L[i, i]


@njit(cache=True, error_model="numpy")
def _projected_step(G, a, goal, h, C, rate, lower, upper, delta):
    """Goal Set CHOMP step with the goal's joint limits as an active set (goalset_chomp.projected_step)."""
    N, n = G.shape
    mh = h.shape[0]
    a_last = a[N - 1]
    active = np.zeros(n, dtype=np.bool_)
    bound = np.zeros(n)
    Ca = np.zeros((mh + n, n))
    for _ in range(n + 1):
        rows = mh
        for r in range(mh):
            for k in range(n):
                Ca[r, k] = C[r, k]
        for k in range(n):
            if active[k]:
                for kk in range(n):
                    Ca[rows, kk] = 0.0
                Ca[rows, k] = 1.0
                rows += 1
        # M = C A⁻¹ Cᵀ = a_last C Cᵀ; right-hand sides C A⁻¹ ∇U = C G[-1] and h
        M = np.empty((rows, rows))
        rhs = np.empty((rows, 2))
        for r in range(rows):
            for q in range(r + 1):
                v = 0.0
                for k in range(n):
                    v += Ca[r, k] * Ca[q, k]
                M[r, q] = a_last * v
                M[q, r] = a_last * v
            v = 0.0
            for k in range(n):
                v += Ca[r, k] * G[N - 1, k]
            rhs[r, 0] = v
        for r in range(mh):
            rhs[r, 1] = h[r]
        r = mh
        for k in range(n):
            if active[k]:
                rhs[r, 1] = goal[k] - bound[k]
                r += 1
        _cholesky_solve_small(M, rhs)     # columns: (C A⁻¹ Cᵀ)⁻¹ C A⁻¹ ∇U and (C A⁻¹ Cᵀ)⁻¹ h
        vm = np.zeros(n)
        vc = np.zeros(n)
        for r in range(rows):
            for k in range(n):
                vm[k] += Ca[r, k] * rhs[r, 0]
                vc[k] += Ca[r, k] * rhs[r, 1]
        for i in range(N):
            for k in range(n):
                delta[i, k] = -rate * (G[i, k] - a[i] * vm[k]) - a[i] * vc[k]
        n_new = 0
        for k in range(n):
            if active[k]:
                continue
            new = goal[k] + delta[N - 1, k]
            if new > upper[k] + 1e-12 or new < lower[k] - 1e-12:
                n_new += 1
        if n_new == 0 or rows + n_new > n:
            return
        for k in range(n):
            if active[k]:
                continue
            new = goal[k] + delta[N - 1, k]
            if new > upper[k] + 1e-12:
                bound[k] = upper[k]
                active[k] = True
            elif new < lower[k] - 1e-12:
                bound[k] = lower[k]
                active[k] = True


@njit(cache=True, error_model="numpy")
def _evaluate(xi, kernel, lam, w, g_obs, work):
    """U = λ f_prior + w f_obs of ``xi``, writing ∇f_obs into ``g_obs``; returns (U, f_prior, f_obs)."""
    (parent, placement, axis, sphere_joint, sphere_offset, sphere_radius, group_center, group_radius,
     sphere_reach, box_R, box_p, box_half, box_bound, cyl_R, cyl_p, cyl_r, cyl_hh, cyl_bound, eps,
     target_cyl, sphere_allowed, approach) = kernel
    X, C, G, W, U, Ow, Zw, V, P, Vg, Pg = work
    f_obs = obstacle_cost_and_gradient(
        xi, parent, placement, axis, sphere_joint, sphere_offset, sphere_radius, group_center, group_radius,
        sphere_reach, box_R, box_p, box_half, box_bound, cyl_R, cyl_p, cyl_r, cyl_hh, cyl_bound, eps,
        target_cyl, sphere_allowed, approach, g_obs, X, C, G, W, U, Ow, Zw, V, P, Vg, Pg)
    T, n = xi.shape
    s = 0.0
    for t in range(T - 1):
        for k in range(n):
            d = xi[t + 1, k] - xi[t, k]
            s += d * d
    f_prior = 0.5 * s * (T - 1)
    return lam * f_prior + w * f_obs, f_prior, f_obs


@njit(cache=True, error_model="numpy")
def _update(xi, g_obs, lam, w, rate, joint_update_limit, lower, upper, chol_l, chol_m, a_col, free_goal,
            h, C, grad, G, delta):
    """One covariant step of ``xi`` in place: Δ = -rate A⁻¹∇U (or the projected step), capped, clipped."""
    T, n = xi.shape
    N = grad.shape[0]
    inv_dt = float(T - 1)
    for i in range(N):
        t = i + 1
        for k in range(n):
            gp = (xi[t, k] - xi[t - 1, k]) * inv_dt
            if t < T - 1:
                gp -= (xi[t + 1, k] - xi[t, k]) * inv_dt
            grad[i, k] = lam * gp + w * g_obs[t, k]
    _cholesky_solve(chol_l, chol_m, grad, G)
    if free_goal:
        _projected_step(G, a_col, xi[T - 1], h, C, rate, lower, upper, delta)
    else:
        for i in range(N):
            for k in range(n):
                delta[i, k] = -rate * G[i, k]
    if joint_update_limit > 0.0:
        peak = 0.0
        for i in range(N):
            for k in range(n):
                peak = max(peak, abs(delta[i, k]))
        if peak > joint_update_limit:
            scale = joint_update_limit / peak
            for i in range(N):
                for k in range(n):
                    delta[i, k] *= scale
    for i in range(N):
        for k in range(n):
            v = xi[i + 1, k] + delta[i, k]
            xi[i + 1, k] = min(max(v, lower[k]), upper[k])


@njit(cache=True, error_model="numpy")
def _goal_residual(xi, kernel, grasp, h, C):
    """h, C at the last waypoint; returns |h|."""
    grasp_joint, grasp_placement, center = grasp
    grasp_residual_jacobian(xi[xi.shape[0] - 1], kernel[0], kernel[1], kernel[2], grasp_joint, grasp_placement,
                            center, h, C)
    hn = 0.0
    for r in range(h.shape[0]):
        hn += h[r] * h[r]
    return np.sqrt(hn)


@njit(cache=True, error_model="numpy")
def scratch(xi, kernel, free_goal):
    """Work arrays of one run (kernel workspace, gradients, step, h, C), allocated once per run."""
    T, n = xi.shape
    S = kernel[5].shape[0]
    N = T - 1 if free_goal else T - 2
    # chomp_kernel.workspace's shapes (X, O, Z with the waypoints innermost) and its empty
    # clearance memo (V ≤ 0), which the run's iterates then share
    work = (np.empty((S, 3, T)), np.empty((T, S)), np.empty((T, S, 3)), np.empty((T, S)),
            np.empty((T, S, 3)), np.empty((n, 3, T)), np.empty((n, 3, T)), np.full((T, S), -1.0),
            np.empty((T, S, 3)), np.full((n, T), -1.0), np.empty((n, 3, T)))
    return work, np.empty((T, n)), np.empty((N, n)), np.empty((N, n)), np.empty((N, n)), np.empty(5), np.empty((5, n))


@njit(cache=True, error_model="numpy")
def one_iteration(xi, kernel, lam, w, rate, joint_update_limit, lower, upper, chol_l, chol_m, a_col, free_goal,
                  grasp, work_arrays):
    """Cost, gradient and one update of ``xi`` in place (what :func:`descend` does per iteration,
    ``work_arrays`` from :func:`scratch`); returns U before the update. For benchmarks and tests."""
    work, g_obs, grad, G, delta, h, C = work_arrays
    U = _evaluate(xi, kernel, lam, w, g_obs, work)[0]
    if free_goal:
        _goal_residual(xi, kernel, grasp, h, C)
    _update(xi, g_obs, lam, w, rate, joint_update_limit, lower, upper, chol_l, chol_m, a_col, free_goal,
            h, C, grad, G, delta)
    return U


@njit(cache=True, error_model="numpy")
def descend(xi, kernel, lam, w, learning_rate, learning_rate_decay, max_iterations, tolerance,
            joint_update_limit, lower, upper, chol_l, chol_m, a_col, free_goal, grasp, feasible_tol, history):
    """Run the covariant descent in place on ``xi`` (T, n); returns (status, iterations, U, f_prior, f_obs).

    ``kernel`` is :attr:`FastObstacleCost.args`, ``grasp`` = (grasp joint, grasp placement (4,4),
    region centre (3,)). ``history`` (max_iterations + 1,) receives U before every update and U of
    the final iterate. ``joint_update_limit <= 0`` disables the step cap.
    """
    work, g_obs, grad, G, delta, h, C = scratch(xi, kernel, free_goal)
    prev = np.inf
    rate = learning_rate
    it = 0
    status = MAX_ITERATIONS
    while True:
        U, f_prior, f_obs = _evaluate(xi, kernel, lam, w, g_obs, work)
        history[it] = U
        finite = np.isfinite(U)
        if finite:
            for t in range(g_obs.shape[0]):
                for k in range(g_obs.shape[1]):
                    if not np.isfinite(g_obs[t, k]):
                        finite = False
        if not finite:
            status = DIVERGED
            break
        feasible = True
        if free_goal:
            feasible = _goal_residual(xi, kernel, grasp, h, C) <= feasible_tol
        if np.isfinite(prev) and abs(prev - U) <= tolerance * abs(prev) and feasible:
            status = CONVERGED
            break
        if it >= max_iterations:
            break
        if U > prev:
            rate *= learning_rate_decay
        prev = U
        _update(xi, g_obs, lam, w, rate, joint_update_limit, lower, upper, chol_l, chol_m, a_col, free_goal,
                h, C, grad, G, delta)
        it += 1
    return status, it, U, f_prior, f_obs


def grasp_matches(robot, region, q: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether :func:`grasp_residual_jacobian` reproduces ``region.residual`` / ``region.jacobian`` at q."""
    h = np.empty(5)
    C = np.empty((5, robot.n_dof))
    grasp_residual_jacobian(np.ascontiguousarray(q, dtype=float), *chain_arguments(robot),
                            *grasp_arguments(robot, region), h, C)
    h_ref = np.asarray(region.residual(robot, q))
    C_ref = np.asarray(region.jacobian(robot, q))
    return h_ref.shape == h.shape and np.allclose(h, h_ref, atol=tol) and np.allclose(C, C_ref, atol=tol)


def grasp_arguments(robot, region) -> tuple:
    """The ``grasp`` argument of :func:`descend` (any centre when there is no region)."""
    chain = robot.chain
    center = np.zeros(3) if region is None else np.array(region.center, dtype=np.float64)
    return int(chain.grasp_joint), np.array(chain.grasp_placement, dtype=np.float64, order="C"), center


def metric_arguments(metric) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cholesky factor (l, m) of A and the last column of A⁻¹, for :func:`descend`."""
    return _metric_arguments(metric.n_waypoints, metric.free_goal)


@functools.lru_cache(maxsize=16)
def _metric_arguments(n_waypoints: int, free_goal: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    metric = smoothness_metric(n_waypoints, free_goal)
    chol_l, chol_m = tridiagonal_cholesky(np.asarray(metric.A))
    return chol_l, chol_m, np.ascontiguousarray(metric.A_inv[:, -1])


def descent_arguments(field, xi0: np.ndarray, metric, *, learning_rate: float, learning_rate_decay: float,
                      smoothness_cost_weight: float, obstacle_cost_weight: float, max_iterations: int,
                      convergence_tolerance: float, joint_update_limit: float | None, robot, region=None,
                      feasible_tol: float = FEASIBLE_TOL) -> tuple:
    """The arguments of :func:`descend` (``xi`` a fresh C-ordered copy of ``xi0``), as
    :func:`fused_descent` passes them: one place fixes their numba types."""
    xi = np.array(xi0, dtype=np.float64, order="C")
    chol_l, chol_m, a_col = metric_arguments(metric)
    history = np.full(int(max_iterations) + 1, np.nan)
    return (xi, field.args, float(smoothness_cost_weight), float(obstacle_cost_weight), float(learning_rate),
            float(learning_rate_decay), int(max_iterations), float(convergence_tolerance),
            -1.0 if joint_update_limit is None else float(joint_update_limit),
            np.ascontiguousarray(robot.lower, dtype=np.float64), np.ascontiguousarray(robot.upper, dtype=np.float64),
            chol_l, chol_m, a_col, bool(metric.free_goal), grasp_arguments(robot, region),
            float(feasible_tol), history)


def compile_step_helpers(field, xi0: np.ndarray, metric, **params) -> None:
    """Compile (or load from numba's cache) the step helpers of :func:`descend` --
    :func:`_goal_residual` and :func:`_update` with the functions they call -- for the argument
    types :func:`descend` gives them (``params`` as for :func:`fused_descent`).

    For a parallel warm-up (:func:`harness_plugins.optimizers.chomp.warm_up`): run in a second
    process while the first compiles the obstacle kernel, which :func:`descend` needs before them,
    these land in the on-disk cache in time, and the first process loads them instead of compiling
    them (numba looks in its cache before it compiles a callee). Nothing is returned or kept.
    """
    (xi, kernel, lam, w, rate, _, _, _, joint_update_limit, lower, upper, chol_l, chol_m, a_col, free_goal,
     grasp, _, _) = descent_arguments(field, xi0, metric, **params)
    # the arrays scratch() would allocate (C-ordered, writable: the same numba types)
    T, n = xi.shape
    N = T - 1 if free_goal else T - 2
    g_obs, grad, G, delta = np.zeros((T, n)), np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    h, C = np.empty(5), np.empty((5, n))
    _goal_residual(xi, kernel, grasp, h, C)
    _update(xi, g_obs, lam, w, rate, joint_update_limit, lower, upper, chol_l, chol_m, a_col, free_goal,
            h, C, grad, G, delta)


def fused_descent(field, xi0: np.ndarray, metric, **params):
    """:func:`descend` with the arguments of ``covariant_descent``; returns a ``DescentResult``.

    ``field`` is a :class:`~harness_plugins.optimizers.chomp_kernel.FastObstacleCost`; ``region``
    the grasp region when ``metric.free_goal`` (checked with :func:`grasp_matches` by the caller);
    ``params`` as for :func:`descent_arguments` (learning_rate, learning_rate_decay,
    smoothness_cost_weight, obstacle_cost_weight, max_iterations, convergence_tolerance,
    joint_update_limit, robot, region, feasible_tol).
    """
    from harness_plugins.optimizers.covariant import DescentResult

    args = descent_arguments(field, xi0, metric, **params)
    xi, history = args[0], args[-1]
    smoothness_cost_weight, obstacle_cost_weight = args[2], args[3]
    status, iterations, U, f_prior, f_obs = descend(*args)
    message = f"non-finite cost or gradient at iteration {iterations}" if status == DIVERGED else ""
    return DescentResult(
        trajectory=xi, cost=float(U),
        cost_prior=float(smoothness_cost_weight * f_prior), cost_obstacle=float(obstacle_cost_weight * f_obs),
        status=STATUS_NAMES[status], iterations=int(iterations),
        cost_history=history[: iterations + 1].copy(), message=message,
    )


# descend links in the obstacle kernel and the kinematics: their files key this module's cache too
cache_depends_on(globals(), _chomp_kernel, _kernels, _arc_length)
