"""Goal Set CHOMP (Dragan, Ratliff & Srinivasa, ICRA 2011; paper §2.1 eq. 2; docs/design.md §5).

The last waypoint is free but constrained to the goal set, h(ξ[T-1]) = 0, here the grasp region of
:class:`harness.world.goalset.GraspRegion` (5 equations, the yaw about the bottle axis free). The
first-order constrained step of eq. 2 with C = ∂h/∂ξ is

    Δξ = -(1/η) A⁻¹ (I - Cᵀ(C A⁻¹ Cᵀ)⁻¹ C A⁻¹) ∇U  -  A⁻¹ Cᵀ (C A⁻¹ Cᵀ)⁻¹ h:

the gradient step projected onto the constraint's tangent space (in the metric A) plus a
Gauss-Newton step back onto the surface. C only touches the last row, so with a = A⁻¹[:, -1]
(the column of the last free waypoint) and G = A⁻¹ ∇U everything reduces to m x m algebra:
C A⁻¹ Cᵀ = a[-1] C_q C_qᵀ and A⁻¹ Cᵀ v = a ⊗ (C_qᵀ v), with C_q = ∂h/∂q at ξ[T-1].

The goal slides along the goal set as the obstacles and the prior push it, which is what widens the
basins of attraction of low-cost solutions (paper §2.1). After the loop a few Gauss-Newton steps
put the goal exactly on the surface (|h| <= 1e-4 is guaranteed or the run is an error) and the
correction is spread over the trajectory as the A-smallest deformation that moves the goal by it.
"""

from __future__ import annotations

import math

import numpy as np
from harness_plugins.optimizers.chomp import Chomp
from harness_plugins.optimizers.covariant import DescentResult, Step
from harness_plugins.optimizers.trajectory import SmoothnessMetric

from harness import hookimpl
from harness.api import Problem

# |h| the final projection aims at, and the one every result must satisfy
PROJECTION_TOL = 1e-7
RESULT_TOL = 1e-4


class GoalConstraint:
    """h(q) and C = ∂h/∂q of the last waypoint, evaluated once per configuration."""

    def __init__(self, robot, region):
        self.robot = robot
        self.region = region
        self._q: np.ndarray | None = None
        self._h = self._C = None

    def at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._q is None or not np.array_equal(q, self._q):
            self._q = np.array(q)
            self._h = self.region.residual(self.robot, q)
            self._C = self.region.jacobian(self.robot, q)
        return self._h, self._C


def _solve_psd(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    # C Cᵀ is singular only at kinematic singularities; a tiny ridge keeps the solve finite there
    ridge = 1e-10 * max(np.trace(M) / len(M), 1e-12)
    return np.linalg.solve(M + ridge * np.eye(len(M)), b)


def projected_step(metric: SmoothnessMetric, constraint: GoalConstraint,
                   lower: np.ndarray, upper: np.ndarray) -> Step:
    """The Goal Set CHOMP update of the module docstring as a ``step(xi, G)`` callable.

    Joint limits at the goal are handled as an active set rather than by clipping: a joint the
    step would push past its limit joins the constraint (row e_j, residual q_j - limit), so the
    goal stays on h = 0 *and* on the limit; clipping it instead would pull the goal off the goal
    set every iteration and the constraint term would fight the clip.
    """
    a = np.ascontiguousarray(metric.A_inv[:, -1])
    a_last = float(a[-1])
    n = len(lower)

    def step(xi: np.ndarray, G: np.ndarray, rate: float) -> np.ndarray:
        h, C = constraint.at(xi[-1])
        goal = xi[-1]
        active = np.zeros(n, dtype=bool)
        bound = np.zeros(n)  # the limit an active joint is held at
        for _ in range(n + 1):
            idx = np.flatnonzero(active)
            Ca = np.vstack([C, np.eye(n)[idx]])
            ha = np.concatenate([h, goal[idx] - bound[idx]])
            M = a_last * (Ca @ Ca.T)
            mult = _solve_psd(M, Ca @ G[-1])   # (C A⁻¹ Cᵀ)⁻¹ C A⁻¹ ∇U
            corr = _solve_psd(M, ha)           # (C A⁻¹ Cᵀ)⁻¹ h
            delta = -rate * (G - np.outer(a, Ca.T @ mult)) - np.outer(a, Ca.T @ corr)
            new = goal + delta[-1]
            above, below = (new > upper + 1e-12) & ~active, (new < lower - 1e-12) & ~active
            violated = above | below
            if not violated.any() or Ca.shape[0] + violated.sum() > n:
                return delta
            bound = np.where(above, upper, np.where(below, lower, bound))
            active |= violated
        return delta

    return step


def project_goal(robot, region, q: np.ndarray, max_iterations: int = 50) -> tuple[np.ndarray, float]:
    """Gauss-Newton (damped least squares) from ``q`` onto h = 0 within the joint limits.

    Returns the projected configuration and its |h|.
    """
    q = np.array(q, dtype=float)
    h = region.residual(robot, q)
    size = _norm(h)
    for _ in range(max_iterations):
        if size <= PROJECTION_TOL:
            break
        C = region.jacobian(robot, q)
        q = np.clip(q - C.T @ _solve_psd(C @ C.T, h), robot.lower, robot.upper)
        h = region.residual(robot, q)
        size = _norm(h)
    return q, size


def _norm(h: np.ndarray) -> float:
    # np.linalg.norm of a float vector is sqrt(h.dot(h)) (the same ddot, a correctly rounded sqrt);
    # its wrapper costs more than the 5-vector's arithmetic, and runs after every descent
    h = np.asarray(h, dtype=float).ravel()
    return math.sqrt(h.dot(h))


# (robot, region class, frame, centre) -> whether the compiled grasp residual is the region's
_GRASP_CHECKED: dict = {}


class GoalSetChomp(Chomp):
    """Goal Set CHOMP: CHOMP whose goal slides on ``problem.region`` (h(ξ[T-1]) = 0).

    Parameters are those of :class:`~harness_plugins.optimizers.chomp.Chomp` (same defaults).
    ``problem.goal`` is where the straight-line initialisation ends; a given ``init`` keeps its
    own end, which the constraint term pulls onto the region. The result's ``goal`` is the final
    goal configuration, on the region to |h| <= 1e-4.
    """

    name = "goalset_chomp"
    version = "1"
    _free_goal = True

    def _constraint(self, problem: Problem) -> GoalConstraint:
        if problem.region is None:
            raise ValueError("Goal Set CHOMP needs problem.region (the goal set h = 0)")
        return GoalConstraint(problem.robot, problem.region)

    def _fused_ok(self, problem: Problem) -> bool:
        # the compiled loop has the side-grasp residual built in; any other region runs in Python
        from harness_plugins.optimizers.covariant_numba import grasp_matches  # numba: imported by a run only

        from harness.world.goalset import GraspRegion  # pinocchio, fcl: likewise (issue 19 item 2)

        region = self._constraint(problem).region
        if not isinstance(region, GraspRegion):
            return False
        # the formulas either are the region's or are not, whatever the configuration: checked once
        # per (robot, region), keyed on what a frozen region's methods read (its centre array
        # itself is unhashable; its bytes keep 0.0 and -0.0 apart, which can only cost a check)
        key = (problem.robot, type(region), region.frame, np.asarray(region.center, dtype=float).tobytes())
        if key not in _GRASP_CHECKED:
            if len(_GRASP_CHECKED) >= 4096:
                _GRASP_CHECKED.clear()
            _GRASP_CHECKED[key] = bool(grasp_matches(problem.robot, region, problem.goal))
        return _GRASP_CHECKED[key]

    def _step(self, problem: Problem, metric: SmoothnessMetric):
        from harness_plugins.optimizers.covariant_numba import FEASIBLE_TOL

        constraint = self._constraint(problem)

        def is_feasible(xi: np.ndarray) -> bool:
            return float(np.linalg.norm(constraint.at(xi[-1])[0])) <= FEASIBLE_TOL

        robot = problem.robot
        return projected_step(metric, constraint, robot.lower, robot.upper), is_feasible

    def _finish(self, problem: Problem, metric: SmoothnessMetric, field, run: DescentResult) -> DescentResult:
        xi = run.trajectory
        robot = problem.robot
        q, residual = project_goal(robot, problem.region, xi[-1])
        before = xi.tobytes()
        a = metric.A_inv[:, -1]
        xi[metric.free] += np.outer(a / a[-1], q - xi[-1])
        np.clip(xi[metric.free], robot.lower, robot.upper, out=xi[metric.free])
        xi[-1] = q
        if xi.tobytes() == before:
            # the goal was on the surface already (most runs): both loops end on an evaluated
            # iterate and report w f_obs of it, the same bits field(xi) would give again (~60 us)
            obstacle = run.cost_obstacle
        else:
            obstacle = self.obstacle_cost_weight * field(xi)[0]
        prior = self.smoothness_cost_weight * metric.cost(xi)
        run.cost_prior, run.cost_obstacle, run.cost = prior, obstacle, prior + obstacle
        run.cost_history = np.append(run.cost_history, run.cost)
        if residual > RESULT_TOL:
            run.status = "error"
            run.message = f"the final goal is off the goal set: |h| = {residual:.2e} > {RESULT_TOL:g}"
        return run


@hookimpl
def harness_register_optimizers(register):
    register("goalset_chomp", GoalSetChomp)
