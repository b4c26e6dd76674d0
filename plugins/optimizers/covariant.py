"""The covariant gradient descent loop shared by CHOMP and Goal Set CHOMP (paper eq. 2; docs/design.md §5).

One iteration evaluates U[ξ] = λ f_prior[ξ] + w f_obs[ξ] and its gradient, turns the gradient into
a step in the metric A (``step``: the plain CHOMP update or the Goal Set CHOMP projected update),
caps the step at ``joint_update_limit`` and keeps the joint limits by clipping. The loop is
independent of what the obstacle term is: a ``field`` is any callable ``field(xi) -> (f_obs,
grad)`` over the full (T, n) trajectory, e.g. the Panda kernels or the 2-D toy of the paper's
Fig. 1 (:mod:`harness_plugins.optimizers.point_robot`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from harness_plugins.optimizers.trajectory import SmoothnessMetric

Field = Callable[[np.ndarray], tuple[float, np.ndarray]]
# step(xi, G, rate) -> Δ over the free rows, with G = A⁻¹ ∇U restricted to the free rows and
# rate = 1/η_t the current learning rate
Step = Callable[[np.ndarray, np.ndarray, float], np.ndarray]


@dataclass
class DescentResult:
    """What :func:`covariant_descent` returns; the costs belong to ``trajectory``."""

    trajectory: np.ndarray
    cost: float
    cost_prior: float        # λ f_prior
    cost_obstacle: float     # w f_obs
    status: str              # converged | max_iterations | diverged
    iterations: int          # updates applied
    cost_history: np.ndarray  # U before each update, and U of the returned trajectory last
    message: str = ""


def chomp_step(xi: np.ndarray, G: np.ndarray, rate: float) -> np.ndarray:
    """The CHOMP update Δξ = -(1/η) A⁻¹ ∇U (Zucker et al. 2013, eq. 12; rate = 1/η)."""
    return -rate * G


def covariant_descent(
    xi0: np.ndarray,
    field: Field,
    metric: SmoothnessMetric,
    step: Step,
    *,
    learning_rate: float,
    learning_rate_decay: float,
    smoothness_cost_weight: float,
    obstacle_cost_weight: float,
    max_iterations: int,
    convergence_tolerance: float,
    joint_update_limit: float | None,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    is_feasible: Callable[[np.ndarray], bool] | None = None,
) -> DescentResult:
    """Minimise U from ``xi0`` with covariant steps.

    Parameters
    ----------
    xi0 : (T, n) array
        Initial trajectory; rows outside ``metric.free`` are never changed.
    field, metric, step
        Obstacle term, smoothness metric, and the update rule (:func:`chomp_step` or the Goal Set
        CHOMP projected step).
    learning_rate : float
        1/η_0, the first step size of eq. 2.
    learning_rate_decay : float
        Whenever U rises from one iteration to the next, 1/η_t is multiplied by this (<= 1): the
        trust region of eq. 2 shrinks, which turns the oscillations a fixed step falls into between
        two obstacles into convergence. 1 keeps the step fixed (plain CHOMP).
    smoothness_cost_weight, obstacle_cost_weight : float
        λ and w in U = λ f_prior + w f_obs.
    max_iterations : int
        Budget of updates.
    convergence_tolerance : float
        Stop when |U_k - U_{k-1}| <= tol · |U_{k-1}| (and ``is_feasible`` holds, if given).
    joint_update_limit : float or None
        The whole step is scaled down so that no entry moves more than this (radians). One scale
        for all joints keeps the step's direction -- for Goal Set CHOMP that is what keeps it in
        the constraint's tangent space; MoveIt scales each joint's column separately.
    lower, upper : (n,) arrays, optional
        Joint limits, enforced by clipping the free rows after every update.
    is_feasible : callable, optional
        ``is_feasible(xi)``: an extra condition for declaring convergence (Goal Set CHOMP: the
        goal is on the constraint surface).
    """
    xi = np.array(xi0, dtype=float)
    free = metric.free
    A_inv = metric.A_inv
    lam, w = float(smoothness_cost_weight), float(obstacle_cost_weight)
    history: list[float] = []
    prev = np.inf
    rate = float(learning_rate)
    status, message = "max_iterations", ""
    iterations = 0
    while True:
        f_obs, g_obs = field(xi)
        f_prior = metric.cost(xi)
        U = lam * f_prior + w * f_obs
        history.append(U)
        if not (np.isfinite(U) and np.all(np.isfinite(g_obs))):
            status, message = "diverged", f"non-finite cost or gradient at iteration {iterations}"
            break
        if (np.isfinite(prev) and abs(prev - U) <= convergence_tolerance * abs(prev)
                and (is_feasible is None or is_feasible(xi))):
            status = "converged"
            break
        if iterations >= max_iterations:
            break
        if U > prev:
            rate *= learning_rate_decay
        prev = U
        grad = lam * metric.gradient(xi)[free] + w * g_obs[free]
        delta = step(xi, A_inv @ grad, rate)
        if joint_update_limit is not None:
            peak = float(np.max(np.abs(delta)))
            if peak > joint_update_limit:
                delta *= joint_update_limit / peak
        xi[free] += delta
        if lower is not None:
            np.clip(xi[free], lower, upper, out=xi[free])
        iterations += 1
    return DescentResult(
        trajectory=xi,
        cost=float(U),
        cost_prior=float(lam * f_prior),
        cost_obstacle=float(w * f_obs),
        status=status,
        iterations=iterations,
        cost_history=np.asarray(history),
        message=message,
    )
