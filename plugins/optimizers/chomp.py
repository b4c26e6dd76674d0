"""CHOMP with a fixed goal (Zucker et al., IJRR 2013; paper §2.1 eq. 1-2; docs/design.md §5).

U[ξ] = λ f_prior[ξ] + w f_obs[ξ] is minimised over the interior waypoints of a (T, n) trajectory
from ``problem.start`` to ``problem.goal`` by covariant steps ξ ← ξ - (1/η) A⁻¹ ∇U
(:mod:`~harness_plugins.optimizers.covariant`), with the smoothness metric of
:mod:`~harness_plugins.optimizers.trajectory` and the arc-length weighted body-sphere obstacle term
computed by the numba kernel (:mod:`~harness_plugins.optimizers.chomp_kernel`) or, for checking,
by the plain reference (:mod:`~harness_plugins.optimizers.chomp_reference`).
"""

from __future__ import annotations

import functools
import threading
import time

import numpy as np
from harness_plugins.optimizers.covariant import DescentResult, Step, chomp_step, covariant_descent
from harness_plugins.optimizers.trajectory import (
    SmoothnessMetric,
    attach_endpoints,
    resample,
    smoothness_metric,
    straight_line,
)

from harness import hookimpl
from harness.api import Optimizer, OptimizerResult, Problem

#: The f_obs implementations a suite may name. Their modules are imported by the first run, not with
#: this one: the kernel's imports numba and the reference's scipy.spatial, which `harness validate`
#: (it only checks the parameters) does not need (issue 19 item 2).
BACKENDS = ("numba", "reference")


def _obstacle_cost_class(backend: str):
    if backend == "numba":
        from harness_plugins.optimizers.chomp_kernel import FastObstacleCost

        return FastObstacleCost
    from harness_plugins.optimizers.chomp_reference import ReferenceObstacleCost

    return ReferenceObstacleCost


# The two caches below are per thread (the key holds the thread's id): a field's scratch buffers
# and a checker's fcl objects are overwritten by every call, and a dask worker may run several
# runs at once in threads (a cluster's workers with nthreads > 1, or a timed-out run still going on
# in its thread), which must not share them.
@functools.lru_cache(maxsize=8)
def _obstacle_field(backend: str, robot, scene, collision_clearance, include_target, approach_fraction,
                    thread: int):
    # one situation's goals share it: building it (~15 us) and its first call's fresh ~300 kB of
    # scratch pages cost more per run than reusing them
    return _obstacle_cost_class(backend)(robot, scene, collision_clearance, include_target,
                                         approach_fraction=approach_fraction)


@functools.lru_cache(maxsize=8)
def _shared_checker(robot, scene, thread: int):
    # one situation's goals share robot and scene; building the fcl hulls is the expensive part
    from harness.world.collision import CollisionChecker

    return CollisionChecker(robot, scene)


def _collision_checker(robot, scene):
    """This thread's collision checker of ``robot`` in ``scene`` (built at its first use)."""
    return _shared_checker(robot, scene, threading.get_ident())


class Chomp(Optimizer):
    """CHOMP trajectory optimizer with a fixed goal.

    Parameters
    ----------
    learning_rate : float, default=8.0
        1/η_0 of the covariant update ξ ← ξ - (1/η) A⁻¹ ∇U. Measured (plugins/optimizers/README.md):
        with λ = 0.003 the smoothness part of a step removes 2.4 % of the deviation from the
        straight line, and the step cap and the decay below keep the obstacle part stable. MoveIt's
        0.01 belongs to its unnormalised acceleration prior and does not transfer.
    smoothness_cost_weight : float, default=0.003
        λ in U = λ f_prior + w f_obs. Measured: MoveIt's 0.1 (``chomp_planning.yaml``) lets
        the prior, which here is ½∫‖ξ'‖² over unit time (½‖goal - start‖² for a straight line),
        pull goals into the table and the bottle: on 213 runs in 24 sampled situations
        (``benchmarks/optimizer_defaults.py``, 2026-12-14) 0.003 gave 97 % collision-free results,
        0.01 96 %, 0.1 75 %, while the goals' final costs spread by a median 114 % per situation.
    obstacle_cost_weight : float, default=1.0
        w in U (MoveIt ``ChompParameters`` default: 1.0).
    collision_clearance : float, default=0.1
        ε of the obstacle potential, metres: a sphere closer than this to an obstacle costs.
        Measured (same runs): MoveIt's 0.2 makes every grasp pay for the table under the hand, so
        goal costs spread only 33 % per situation (114 % at 0.1) and 25 % of the results collide;
        0.05 gives as many collision-free results here (97 %) and a wider spread (196 %); 0.1 is
        kept from the earlier measurement, where 0.05 left more results in collision.
    max_iterations : int, default=1000
        Update budget (MoveIt ``ChompParameters``: 50, panda ``chomp_planning.yaml``: 500). At the
        default tolerance runs from straight lines need 124 (median), 219 (90th percentile), 545
        (99th) and at most 602 of 169 runs (20 sampled situations, every kept goal; see
        ``benchmarks/noise_floor_defaults.py``), so the budget only stops runs that would not
        converge.
    joint_update_limit : float, default=0.1
        Largest change of any joint at any waypoint in one update, rad (MoveIt: 0.1). The whole
        update is scaled down to respect it (MoveIt scales each joint's column; one common scale
        keeps the Goal Set CHOMP step in the constraint's tangent space).
    n_waypoints : int, default=64
        T, rows of the trajectory including start and goal (docs/design.md §8).
    convergence_tolerance : float, default=1e-5
        Stop when |U_k - U_{k-1}| <= tol |U_{k-1}| (and, for Goal Set CHOMP, |h| <= 1e-3).
        Measured on 60 sampled (situation, goal) pairs (``python benchmarks/noise_floor_defaults.py``):
        final costs lie a median 0.022 % (90th percentile 0.058 %) above those of a run to 1e-7;
        at the earlier default 1e-3 they lay 1.5 % (3.6 %) above, as large as the differences a
        leaderboard has to resolve, and 1e-4 leaves 0.19 % (0.39 %).
    learning_rate_decay : float, default=0.5
        Factor applied to the learning rate whenever U rises (the η_t of paper eq. 2 growing):
        without it runs that overshoot between obstacles oscillate until the budget (8 of 213 runs
        reach the 1000 iterations). 1.0 gives plain fixed-step CHOMP.
    include_target : bool, default=True
        Whether the target bottle is an obstacle of f_obs (the hand must not sweep through it).
    target_approach_fraction : float, default=0.2
        a of the allowed-contact rule (:mod:`harness.world.contact`): during the last a of the
        trajectory's normalised time the target's cost on the links that close around it (the
        robot file's ``allowed_target_contact``) fades linearly to zero at the goal, and their
        contact with it is not a collision. Every other link always pays for the target.
    collision_check_step : float, default=0.02
        Joint-space step of the densely interpolated final trajectory checked with python-fcl, rad
        (:meth:`CollisionChecker.trajectory_collision_free` default). A final trajectory with a
        forbidden contact (anything but the allowed links touching the target during the approach)
        gets ``status="collision"``, a failed status, with what it touched in ``message``.
    backend : {"numba", "reference"}, default="numba"
        Which implementation of f_obs and its gradient to use (identical results).
    fused : bool, default=True
        With the numba backend, run the whole loop compiled
        (:mod:`~harness_plugins.optimizers.covariant_numba`) instead of the Python loop; same
        algorithm, same results to rounding.

    Notes
    -----
    Joint limits are kept by clipping every free waypoint to ``[robot.lower, robot.upper]`` after
    every update (the update's A⁻¹ smoothing keeps clipped trajectories smooth in practice);
    Goal Set CHOMP holds a goal joint at its limit through the constraint instead (see
    :func:`~harness_plugins.optimizers.goalset_chomp.projected_step`). Self-collision is not part
    of U (docs/design.md §5); the final python-fcl verdict does include it.
    """

    name = "chomp"
    version = "1"
    _free_goal = False

    #: independent pieces of :meth:`warm_up` that separate processes can compile at once
    #: (harness/warmup.py); ``warm_up(robot)`` without a part does them all
    warm_up_parts = ("descent", "check")
    #: what the warm-up leaves behind is numba's on-disk cache alone: a driver that finds it still
    #: holding every kernel compiled last time skips the background warm-up (harness/warmup_record.py)
    warm_up_numba_only = True

    @staticmethod
    def warm_up(robot_name: str = "panda", part: str | None = None) -> float:
        """Compile (or load from numba's cache) the kernels; see the module's :func:`warm_up`.

        Looked up by the experience builder's per-worker warm-up on the optimizer class.
        """
        return warm_up(robot_name, part)

    def __init__(
        self,
        learning_rate: float = 8.0,
        smoothness_cost_weight: float = 0.003,
        obstacle_cost_weight: float = 1.0,
        collision_clearance: float = 0.1,
        max_iterations: int = 1000,
        joint_update_limit: float = 0.1,
        n_waypoints: int = 64,
        convergence_tolerance: float = 1e-5,
        learning_rate_decay: float = 0.5,
        include_target: bool = True,
        target_approach_fraction: float = 0.2,
        collision_check_step: float = 0.02,
        backend: str = "numba",
        fused: bool = True,
    ):
        self.learning_rate = learning_rate
        self.smoothness_cost_weight = smoothness_cost_weight
        self.obstacle_cost_weight = obstacle_cost_weight
        self.collision_clearance = collision_clearance
        self.max_iterations = max_iterations
        self.joint_update_limit = joint_update_limit
        self.n_waypoints = n_waypoints
        self.convergence_tolerance = convergence_tolerance
        self.learning_rate_decay = learning_rate_decay
        self.include_target = include_target
        self.target_approach_fraction = target_approach_fraction
        self.collision_check_step = collision_check_step
        self.backend = backend
        self.fused = fused

    def check_params(self) -> None:
        """Raise ``ValueError`` naming the first parameter whose value no run could use
        (``harness validate`` calls this on the suite's parameters, before any run)."""
        positive = ("learning_rate", "collision_clearance", "convergence_tolerance", "joint_update_limit",
                    "collision_check_step")
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        for name in ("smoothness_cost_weight", "obstacle_cost_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"{name} must be a non-negative number, got {value!r}")
        for name, lowest in (("max_iterations", 1), ("n_waypoints", 3)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
                raise ValueError(f"{name} must be an integer of at least {lowest}, got {value!r}")
        d = self.learning_rate_decay
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0 < d <= 1:
            raise ValueError(f"learning_rate_decay must be in (0, 1], got {d!r}")
        a = self.target_approach_fraction
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0 < a <= 1:
            raise ValueError(f"target_approach_fraction must be in (0, 1], got {a!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {sorted(BACKENDS)}, got {self.backend!r}")

    # ------------------------------------------------------------------ pieces subclasses change
    def initial_trajectory(self, problem: Problem, init: np.ndarray | None = None) -> np.ndarray:
        """The straight line to ``problem.goal``, or ``init`` resampled to ``n_waypoints`` with its
        endpoints moved to the problem's start and goal (see :func:`attach_endpoints`)."""
        if init is None:
            return straight_line(problem.start, problem.goal, self.n_waypoints)
        traj = resample(init, self.n_waypoints)
        if traj.shape[1] != len(problem.start):
            raise ValueError(f"init has {traj.shape[1]} joints, the robot {len(problem.start)}")
        return attach_endpoints(traj, problem.start, None if self._free_goal else problem.goal)

    def obstacle_field(self, problem: Problem):
        """``field(xi) -> (f_obs, grad)`` for the problem's robot and scene, shared by every run
        with the same robot, scene and obstacle parameters in this thread (a field holds no state
        between calls but its scratch buffers, which it overwrites before reading)."""
        if self.backend not in BACKENDS:
            raise ValueError(f"unknown backend {self.backend!r}; choose from {sorted(BACKENDS)}")
        return _obstacle_field(self.backend, problem.robot, problem.scene, self.collision_clearance,
                               self.include_target, self.target_approach_fraction, threading.get_ident())

    def _step(self, problem: Problem, metric: SmoothnessMetric) -> tuple[Step, object]:
        return chomp_step, None

    def _finish(self, problem: Problem, metric: SmoothnessMetric, field, run: DescentResult) -> DescentResult:
        return run

    # ------------------------------------------------------------------ the run
    def _descent_params(self) -> dict:
        return {
            "learning_rate": self.learning_rate,
            "learning_rate_decay": self.learning_rate_decay,
            "smoothness_cost_weight": self.smoothness_cost_weight,
            "obstacle_cost_weight": self.obstacle_cost_weight,
            "max_iterations": self.max_iterations,
            "convergence_tolerance": self.convergence_tolerance,
            "joint_update_limit": self.joint_update_limit,
        }

    def descend(self, problem: Problem, xi0: np.ndarray, field=None) -> DescentResult:
        """Run the covariant descent from ``xi0`` (no collision check, no timing)."""
        metric = smoothness_metric(self.n_waypoints, self._free_goal)
        field = self.obstacle_field(problem) if field is None else field
        params = self._descent_params()
        from harness_plugins.optimizers.chomp_kernel import FastObstacleCost
        from harness_plugins.optimizers.covariant_numba import fused_descent

        if self.fused and isinstance(field, FastObstacleCost) and self._fused_ok(problem):
            region = problem.region if self._free_goal else None
            run = fused_descent(field, xi0, metric, robot=problem.robot, region=region, **params)
        else:
            step, is_feasible = self._step(problem, metric)
            run = covariant_descent(xi0, field, metric, step, lower=problem.robot.lower, upper=problem.robot.upper,
                                    is_feasible=is_feasible, **params)
        if run.status == "diverged":
            return run
        return self._finish(problem, metric, field, run)

    def _fused_ok(self, problem: Problem) -> bool:
        """Whether the compiled loop computes what the Python loop would (always, for a fixed goal)."""
        return True

    def solve(self, problem: Problem, init: np.ndarray | None = None) -> OptimizerResult:
        """Optimise from the straight line to ``problem.goal`` (or from ``init``).

        Failures are values: an exception becomes ``status="error"`` with its message, a NaN or
        infinite cost ``status="diverged"`` (costs NaN, ``collision_free`` False).
        """
        t0 = time.perf_counter()
        xi0 = None
        try:
            xi0 = self.initial_trajectory(problem, init)
            run = self.descend(problem, xi0)
            traj = run.trajectory
            collision_free = False
            status, message = run.status, run.message
            if run.status == "diverged":
                cost = prior = obstacle = float("nan")
            else:
                cost, prior, obstacle = run.cost, run.cost_prior, run.cost_obstacle
                checker = _collision_checker(problem.robot, problem.scene)
                tau, touched = checker.trajectory_first_contact(
                    traj, self.collision_check_step, approach_fraction=self.target_approach_fraction)
                collision_free = tau is None
                if not collision_free and status != "error":
                    status = "collision"
                    message = "; ".join(m for m in (
                        message, f"final trajectory touches {', '.join(touched) or 'something'} at τ = {tau:.3f}") if m)
            return OptimizerResult(
                trajectory=traj, cost=cost, cost_prior=prior, cost_obstacle=obstacle,
                status=status, iterations=run.iterations, wall_s=time.perf_counter() - t0,
                goal=traj[-1].copy(), collision_free=collision_free, message=message,
                cost_history=run.cost_history,
            )
        except Exception as exc:  # noqa: BLE001 - a failed run is a recorded outcome, not a crashed suite
            n = len(problem.start)
            traj = xi0 if xi0 is not None else np.empty((0, n))
            return OptimizerResult(
                trajectory=traj, cost=float("nan"), cost_prior=float("nan"), cost_obstacle=float("nan"),
                status="error", iterations=0, wall_s=time.perf_counter() - t0,
                goal=np.asarray(problem.goal, dtype=float).copy(), collision_free=False,
                message=f"{type(exc).__name__}: {exc}",
            )


def warm_up(robot_name: str = "panda", part: str | None = None) -> float:
    """Compile the numba kernels of both optimizers and of the collision check, or load them from
    numba's on-disk cache.

    A process's first run otherwise pays for it (tens of seconds into an empty cache, ~0.3 s from
    the cache); an executor's per-worker warm-up can call this. Returns the seconds it took.

    ``part`` (one of :attr:`Chomp.warm_up_parts`; ``None``: all) lets two processes share an empty
    cache's compile (harness/warmup.py): ``"descent"`` compiles the obstacle kernel and the
    compiled descent (:func:`~harness_plugins.optimizers.covariant_numba.descend`); ``"check"``
    first the descent's step helpers, which the ``"descent"`` process then finds in the cache
    while it is still compiling the obstacle kernel
    (:func:`~harness_plugins.optimizers.covariant_numba.compile_step_helpers`), then the
    collision check's kernels. The two take about as long.
    """
    from harness_plugins.optimizers.goalset_chomp import GoalSetChomp, project_goal

    from harness.world.goalset import grasp_region_for
    from harness.world.robot import load_robot
    from harness.world.scene import Box, Cylinder, Scene

    if part not in (None, *Chomp.warm_up_parts):
        raise ValueError(f"part must be one of {Chomp.warm_up_parts} or None, got {part!r}")
    t0 = time.perf_counter()
    robot = load_robot(robot_name)
    scene = Scene(Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1)), Cylinder(0.03, 0.2, (0.55, 0.0, 0.3)))
    region = grasp_region_for(scene, 0.0, robot)
    goal, _ = project_goal(robot, region, robot.nominal)
    problem = Problem(robot, scene, robot.nominal, goal, region)
    if part == "check":
        from harness_plugins.optimizers.covariant_numba import compile_step_helpers

        opt = GoalSetChomp(max_iterations=1, n_waypoints=8)
        compile_step_helpers(opt.obstacle_field(problem), opt.initial_trajectory(problem),
                             smoothness_metric(opt.n_waypoints, True), robot=robot, region=region,
                             **opt._descent_params())
    if part in (None, "descent"):
        for cls in (Chomp, GoalSetChomp):
            opt = cls(max_iterations=1, n_waypoints=8)
            opt.descend(problem, opt.initial_trajectory(problem))
    if part in (None, "check"):
        # the python-fcl judge's compiled kernels (harness.world.cull): the trajectory check, once
        # on segments the scene clears (the self-collision culling runs only there), and a
        # single-configuration query
        checker = _collision_checker(robot, scene)
        line = straight_line(robot.nominal, goal, 8)
        checker.trajectory_first_contact(line, approach_fraction=Chomp().target_approach_fraction)
        checker.trajectory_first_contact(np.stack([robot.nominal, robot.nominal]))
        checker.in_collision(goal, allow_target_contact=True)
    return time.perf_counter() - t0


@hookimpl
def harness_register_optimizers(register):
    register("chomp", Chomp)
