"""Data contracts shared by the core and the plugins.

Everything a plugin receives or returns is defined here, so a third-party plugin needs nothing
else from the core. Shapes use ``n`` for the robot's degrees of freedom and ``T`` for waypoints.

The plugin protocol
-------------------
A plugin registers a *factory* (usually the class itself) under a name. Besides the required
members (``solve``; ``columns`` and ``compute``; ``fit`` and ``score`` or ``choose``) the core may use
these optional members, each with the default that applies when a plugin does not define it. The
core reads them only through the functions of this module (:func:`optimizer_warm_up`,
:func:`optimizer_warm_up_parts`, :func:`optimizer_warm_up_numba_only`, :func:`optimizer_n_waypoints`, :func:`learner_variants`, :func:`learner_grid`,
:func:`needs_outcomes`, :func:`predicts_cost`, :func:`predict_cost`, :func:`learner_fit_signature`,
:func:`learner_declares_fit_signature`, :func:`optimizer_params`, :func:`result_extras`,
:func:`check_plugin_params`), never
by probing plugins itself.

==========================  =========================  =========================================
member                      default                    meaning
==========================  =========================  =========================================
optimizer ``warm_up``       none                       ``factory.warm_up(robot_name)``: per-process
                                                       set-up (imports, compiled kernels), called
                                                       once per worker before its first run,
                                                       outside the run's time limit
optimizer                   ``()``                     names of independent pieces of ``warm_up``,
``warm_up_parts``                                      each ``warm_up(robot_name, part)``: a fresh
                                                       checkout compiles them in one process each
                                                       (harness/warmup.py)
optimizer                   ``False``                  the warm-up's only lasting effect is numba's
``warm_up_numba_only``                                 on-disk cache: when that still holds all it
                                                       compiled last time, the driver skips the
                                                       background warm-up (harness/warmup_record.py)
optimizer ``n_waypoints``   ``64``                     T of the trajectories ``solve`` returns; the
                                                       features' straight lines have as many rows
optimizer ``version``       ``"0"``                    part of every cache key: bump it when the
                                                       results change
optimizer ``get_params``    the suite's parameters     every parameter, defaults included, for the
                                                       cache key (:class:`Estimator` has it)
result ``message``,         ``""``, the trajectory's   what :class:`OptimizerResult` has beyond the
``goal``, ``wall_s``,       last row, the harness's    trajectory, costs, status, iterations and
``cost_history``            clock, none                ``collision_free``
optimizer or feature        nothing checked            ``instance.check_params()`` raises
``check_params``                                       ``ValueError`` naming a parameter whose value
                                                       is unusable; ``harness validate`` calls it on
                                                       the instance the suite's params build, so a
                                                       bad value is a FILE:LINE:COL problem before
                                                       any run
learner ``variants``        ``(None,)``                the variants a suite may ask for
learner                     ``{}``                     ``{param: [values]}`` the core searches on
``hyperparameter_grid``                                the validation split
learner ``needs_outcomes``  ``False``                  ``choose`` receives rows that still hold
                                                       the outcome columns (the oracle only)
learner ``predicts_cost``   ``False``                  the learner's scores are cost predictions
                                                       (Fig. 6 plots them against the true cost)
learner ``predict_cost``    ``score``                  predicted final cost per row, read only when
                                                       ``predicts_cost`` is true
learner ``fit_signature``   ``None`` (never shared)    ``learner.fit_signature()``, a hashable: two
                                                       learners with equal signatures, fitted on the
                                                       same table, choose alike and predict alike
                                                       everywhere, so the validation search fits
                                                       them once (harness/methods_stage.py)
==========================  =========================  =========================================
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping, Sequence

import numpy as np

if TYPE_CHECKING:  # imported lazily: pinocchio is slow to import, pandas is needed only by a table's user
    import pandas as pd

    from harness.world.goalset import GoalSet, GraspRegion
    from harness.world.robot import Robot
    from harness.world.scene import Scene
    from harness.world.situations import Situation

STATUSES = ("converged", "max_iterations", "diverged", "error", "crashed", "timeout", "collision")
FAILED_STATUSES = frozenset({"diverged", "error", "crashed", "timeout", "collision"})
# A colliding result is an outcome the benchmark scores (as the situation's worst collision-free
# goal), not a failure of the harness: only these statuses make `harness run` exit 3.
RUN_ERROR_STATUSES = FAILED_STATUSES - {"collision"}

# --------------------------------------------------------------------------------------------
# Table columns
# --------------------------------------------------------------------------------------------
#: Columns that identify a row of the goal table (one per situation and kept goal).
ID_COLUMNS = ("situation_id", "split", "yaw_index", "yaw")
#: Columns an optimizer run brings into the goal table: outcomes, never inputs. A feature plugin
#: declaring one of these names is refused when it registers; a suite's ``features.columns`` may not
#: name one; a learner's ``choose`` never sees them (unless it sets ``needs_outcomes``).
OUTCOME_COLUMNS = (
    "run_key", "situation_key", "final_yaw", "goal_q", "cost", "cost_prior", "cost_obstacle", "status",
    "iterations", "wall_s", "collision_free", "artifact", "checksum", "error", "optimizer",
    "optimizer_version", "init",
)
#: Prefixes the core fills itself: ``desc_*`` (situation descriptor), ``raw_*`` (every learner column
#: before domain adaptation and standardisation) and ``situation_mean_*`` (paper §3.1.2).
RESERVED_PREFIXES = ("desc_", "raw_", "situation_mean_")


def reserved_column(name: str) -> bool:
    """Whether ``name`` is a column the core fills (identity, outcome or a reserved prefix)."""
    return not name or name in ID_COLUMNS or name in OUTCOME_COLUMNS or name.startswith(RESERVED_PREFIXES)


# --------------------------------------------------------------------------------------------
# scikit-learn's estimator API, with scikit-learn imported on first use
# --------------------------------------------------------------------------------------------
class Estimator:
    """scikit-learn's estimator API (``get_params``, ``set_params``, ``repr``; ``sklearn.base.clone``
    works on it) for the plugin base classes, without importing scikit-learn until it is used.

    Why not ``sklearn.base.BaseEstimator`` as the base: importing it costs about 1.5 s (``sklearn.utils``
    imports ``scipy.stats``), which every plugin module paid through this module, so that
    ``harness validate`` — which never calls these methods — took 3 s (issue 19 item 2). The methods
    are not rewritten here: each runs scikit-learn's own on a view of the object (:func:`_as_sklearn`),
    so parameters, nested ``component__param`` names, ``clone`` and the repr are exactly scikit-learn's.
    One read is done here without scikit-learn: ``get_params(deep=False)`` (the driver's key of every
    run on its optimizer's parameters, :func:`optimizer_params`, and of every fit it may share), by
    BaseEstimator's own rule and held to it by the tests.
    Not carried over: ``isinstance(obj, BaseEstimator)`` is false, BaseEstimator's other members (HTML
    repr, tags, metadata routing) are absent, and a subclass's own ``get_params`` override is not what
    ``set_params`` and the repr call; the harness uses none of these.
    """

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The ``__init__`` keyword parameters and their values (BaseEstimator.get_params).

        ``deep=False`` is read by BaseEstimator's rule without importing scikit-learn
        (:func:`_init_params`): the driver asks it of every grid point's learner to find the fits
        two methods share, while the workers wait for their first task."""
        if not deep:
            return _init_params(self)
        return _as_sklearn(self).get_params(deep=deep)

    def set_params(self, **params: Any) -> Estimator:
        """Set parameters, nested ones as ``component__param``; returns ``self`` (scikit-learn's)."""
        _as_sklearn(self).set_params(**params)
        return self

    def __repr__(self) -> str:
        return repr(_as_sklearn(self))


@functools.cache
def _sklearn_view_class(cls: type) -> type:
    """``cls`` with ``sklearn.base.BaseEstimator`` ahead of it in the MRO, so BaseEstimator's methods
    win over :class:`Estimator`'s delegating ones while everything else (``__init__``, whose signature
    names the parameters; class defaults; properties) is ``cls``'s."""
    from sklearn.base import BaseEstimator

    return type(cls.__name__, (BaseEstimator, cls),
                {"__module__": cls.__module__, "__qualname__": cls.__qualname__, "__doc__": cls.__doc__})


def _as_sklearn(obj: Estimator) -> Any:
    """A BaseEstimator that *is* ``obj``'s state: it shares ``obj.__dict__`` (the same dict object), so
    what scikit-learn reads comes from ``obj`` and what ``set_params`` writes lands in ``obj``."""
    view = object.__new__(_sklearn_view_class(type(obj)))
    view.__dict__ = obj.__dict__
    return view


# --------------------------------------------------------------------------------------------
# Optimizers
# --------------------------------------------------------------------------------------------
@dataclass
class Problem:
    """One trajectory optimisation problem.

    Attributes
    ----------
    robot : harness.world.robot.Robot
        The arm: ``n_dof``, ``joint_names``, joint limits ``lower`` and ``upper`` ((n,) arrays, rad),
        ``nominal`` (its default start), ``clip(q)``; collision spheres ``sphere_link`` (the link of
        each of the S spheres), ``sphere_center_local`` (S, 3) in the link frames and
        ``sphere_radius`` (S,), metres; forward kinematics ``sphere_centers(q)`` (S, 3) and
        ``sphere_jacobians(q)`` (S, 3, n), ``frame_pose(q, frame=None)`` (rotation, position; the
        grasp frame by default), ``frame_jacobian(q, frame=None)`` (6, n) and ``link_poses(q)``;
        ``chain`` holds the same kinematics as plain arrays for compiled kernels.
    scene : harness.world.scene.Scene
        ``table``, ``target`` (the bottle) and ``obstacles`` (clutter), all boxes and cylinders in the
        robot's base frame, listed by ``primitives`` as ``table``, ``target``, ``obstacle_<i>``.
        ``signed_distance(points, include_target=True)`` (N,) and
        ``signed_distance_and_gradient(points, include_target=True)`` give the exact signed distance
        to their union (negative inside); ``arrays(include_target)`` the same primitives as arrays.
        The table and the clutter always count for collision; the target counts too, except for the
        links the robot data file lists as ``allowed_target_contact`` (hand, fingers) during the
        final approach into the grasp. That rule is the world model's (:mod:`harness.world.contact`),
        not the optimizer's: an optimizer asks
        ``harness.world.collision.CollisionChecker(robot, scene)`` —
        ``trajectory_first_contact(trajectory)`` (first forbidden contact: normalised time and what
        it touches) or ``trajectory_collision_free(trajectory)`` — and weights the target's cost with
        the same module rather than re-deriving it.
    start : (n,) array
        Fixed first configuration ξ[0].
    goal : (n,) array
        The goal configuration the straight-line initialisation ends at (fixed for CHOMP).
    region : GraspRegion or None
        The goal-set constraint h(ξ[T-1]) = 0 for Goal Set CHOMP; ``None`` means a fixed goal.

    For a unit test, :func:`harness.checks.example_problem` builds a real one (a table, the bottle,
    one box, goals from real IK).
    """

    robot: "Robot"
    scene: "Scene"
    start: np.ndarray
    goal: np.ndarray
    region: "GraspRegion | None" = None


@dataclass
class OptimizerResult:
    """What an optimizer returns.

    Attributes
    ----------
    trajectory : (T, n) array
        Row 0 is ``problem.start``, row T-1 the final goal configuration; finite.
    cost, cost_prior, cost_obstacle : float
        The cost convention: ``cost = cost_prior + cost_obstacle``, where ``cost_prior`` (the
        smoothness term, weight included) is positive for any trajectory that moves and
        ``cost_obstacle`` is non-negative. ``cost`` is the number the benchmark compares across goals
        (the paper's U), so it must be positive and comparable between the goals of one problem.
    status : str
        One of :data:`STATUSES`; those in :data:`FAILED_STATUSES` mark a run that produced no usable
        trajectory. A non-finite cost or trajectory is recorded as ``diverged`` whatever the status.
    iterations : int
    wall_s : float
        Time spent in ``solve``, seconds.
    goal : (n,) array
        The final goal configuration (``trajectory[-1]``; Goal Set CHOMP may have moved it).
    collision_free : bool
        Whether the final trajectory is free of forbidden contact by the world model's rule
        (:meth:`harness.world.collision.CollisionChecker.trajectory_collision_free`). A trajectory
        that is not gets ``status="collision"`` (a failed status): the benchmark never scores a
        colliding run as a success.
    message : str
        Free text for a human (why it stopped); kept in ``runs.csv``.
    cost_history : array or None
        The cost after each iteration, for plots.
    """

    trajectory: np.ndarray
    cost: float
    cost_prior: float
    cost_obstacle: float
    status: str
    iterations: int
    wall_s: float
    goal: np.ndarray
    collision_free: bool
    message: str = ""
    cost_history: np.ndarray | None = None


class Optimizer(Estimator):
    """Base class for optimizers (scikit-learn style: ``__init__`` only stores keyword parameters).

    Subclasses set ``name`` and ``version`` (part of every cache key) and implement ``solve``.
    ``n_waypoints`` (usually a constructor parameter) is T of the returned trajectory. An optional
    ``warm_up(robot_name)`` static method does per-process set-up (see the module docstring).
    ``harness.checks.check_optimizer`` checks the contract on a small problem.
    """

    name: str = "optimizer"
    version: str = "0"
    n_waypoints: int = 64

    def solve(self, problem: Problem, init: np.ndarray | None = None) -> OptimizerResult:
        raise NotImplementedError


# --------------------------------------------------------------------------------------------
# Features
# --------------------------------------------------------------------------------------------
@dataclass
class FeatureContext:
    """Everything a feature may look at for one situation: never the optimizer's results.

    Attributes
    ----------
    situation : harness.world.situations.Situation
        ``situation_id``, ``split``, ``start`` (n,) and ``descriptor()``.
    robot, scene
        As in :class:`Problem`.
    goal_set : harness.world.goalset.GoalSet
        ``goals`` (the kept goals, each with ``q`` (n,), ``yaw`` and ``yaw_index``), ``region`` (the
        grasp region) and ``dropped`` (goals removed by IK or collision, with reasons).
    straight_lines : (n_goals, T, n) array
        ``straight_lines[i]`` is the straight line from the start to ``goal_set.goals[i].q``, with
        T the optimizer's ``n_waypoints``.

    ``compute`` returns one finite value per kept goal, in ``goal_set.goals`` order, for every
    declared column. :func:`harness.checks.example_feature_context` builds a real one for tests.
    """

    situation: "Situation"
    robot: "Robot"
    scene: "Scene"
    goal_set: "GoalSet"
    straight_lines: np.ndarray


class Feature(Estimator):
    """Base class for feature plugins: ``columns`` names what ``compute`` returns.

    A column may not be a reserved name (:func:`reserved_column`: identity, outcome or a reserved
    prefix); registration refuses a class declaring one. ``harness.checks.check_feature`` checks the
    contract on a real situation.
    """

    columns: tuple[str, ...] = ()

    def compute(self, context: FeatureContext) -> dict[str, np.ndarray]:
        raise NotImplementedError


# --------------------------------------------------------------------------------------------
# Learners
# --------------------------------------------------------------------------------------------
@dataclass
class GoalTable:
    """Rows of (situation, goal) pairs that a learner fits on or chooses from.

    ``frame`` columns: :data:`ID_COLUMNS`; the learner columns ``feature_columns`` (domain-adapted
    and standardised with training statistics); ``raw_<column>`` for each of them, the value before
    adaptation and standardisation (what a heuristic such as "shortest distance" ranks by); every
    other column the feature plugins computed; descriptor columns ``desc_0..`` (the situation
    descriptor, for nearest-neighbour methods); and, on training data only, the outcome columns
    (:data:`OUTCOME_COLUMNS`: ``cost``, ``status``, ``collision_free``, ``run_key``, ...). At choose
    time the rows carry no outcome column (:meth:`without_outcomes`), unless the learner sets
    ``needs_outcomes``. ``trajectory(run_key)`` loads a stored final trajectory (training data only).
    ``extras`` is carried along with the table (sub-tables share it) for a caller's own use; the
    core neither fills nor reads it.
    """

    frame: pd.DataFrame
    feature_columns: tuple[str, ...]
    trajectory: Callable[[str], np.ndarray] | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def X(self) -> np.ndarray:
        """The feature matrix (rows, ``feature_columns``): :meth:`matrix` of the feature columns."""
        return self.matrix(self.feature_columns)

    def matrix(self, columns: Sequence[str]) -> np.ndarray:
        """The float64 matrix (rows, ``columns``) of any of the frame's columns, column-major.

        ``frame.loc[:, columns].to_numpy(dtype=float)`` bit for bit and in its layout, built column
        by column: selecting the columns builds a new frame first (~0.3-0.8 ms), and learners take
        the matrix of every situation they score. The layout is kept because numpy's and the BLAS's
        sums run in another order over a row-major copy.
        """
        columns = list(columns)
        frame = self.frame
        return np.array([frame[c].to_numpy(dtype=float) for c in columns]).reshape(len(columns), len(frame)).T

    @property
    def cost(self) -> np.ndarray:
        return self.frame["cost"].to_numpy(dtype=float)

    @property
    def situation_ids(self) -> np.ndarray:
        return self.frame["situation_id"].to_numpy()

    @property
    def descriptor_columns(self) -> list[str]:
        return [c for c in self.frame.columns if c.startswith("desc_")]

    def groups(self) -> Iterator[tuple[str, "GoalTable"]]:
        """One sub-table per situation, in order of first appearance."""
        for sid, sub in self.frame.groupby("situation_id", sort=False):
            yield sid, GoalTable(sub, self.feature_columns, self.trajectory, self.extras)

    def without_outcomes(self) -> "GoalTable":
        """The same rows with every outcome column removed (what a learner sees when choosing)."""
        hidden = [c for c in OUTCOME_COLUMNS if c in self.frame.columns]
        return GoalTable(self.frame.drop(columns=hidden), self.feature_columns, None, self.extras)


@dataclass
class Choice:
    """A method's decision for one situation.

    Either ``row`` (position in the rows passed to ``choose``) — start the optimizer from the
    straight line to that goal — or ``init_trajectory`` (T, n): run the optimizer from it, or
    ``probabilities`` (one per row, summing to 1): the method is a distribution over the goals and
    is scored by its exact expected loss (the ``random`` baseline).
    """

    row: int | None = None
    init_trajectory: np.ndarray | None = None
    note: str = ""
    probabilities: np.ndarray | None = None


class Learner(Estimator):
    """Base class for learners and baselines (scikit-learn style).

    Class attributes
    ----------------
    variants : tuple
        ``("vanilla", "data_efficient")`` for the paper's learners, ``(None,)`` for baselines.
    needs_outcomes : bool
        True only for the oracle: ``choose`` then receives rows that still hold ``cost``.
    predicts_cost : bool
        True when ``predict_cost`` (by default ``score``) predicts the final cost of each row.

    ``hyperparameter_grid(variant)`` returns ``{param: [values...]}`` that the core searches on the
    validation split (the core does the search, not each learner). ``fit`` returns ``self`` and keeps
    its fitted state in attributes ending in ``_``. ``score`` returns one number per row, lower is
    better; the default ``choose`` takes the lowest score. ``harness.checks.check_learner`` checks
    the contract.
    """

    variants: tuple[str | None, ...] = ("vanilla", "data_efficient")
    needs_outcomes: bool = False
    predicts_cost: bool = False

    @classmethod
    def hyperparameter_grid(cls, variant: str | None) -> dict[str, list[Any]]:
        return {}

    @classmethod
    def validation_criterion(cls, variant: str | None) -> str:
        """How the core ranks the grid on validation: ``"loss_over_min"`` (mean loss over min of the
        choices) or ``"low_cost_fit_error"`` (RMSE of ``score`` as a predicted cost on the low- and
        medium-cost validation rows, paper Fig. 6; for cost regressors). See harness/evaluation.py."""
        return "loss_over_min"

    def fit(self, table: GoalTable) -> "Learner":
        raise NotImplementedError

    def score(self, table: GoalTable) -> np.ndarray:
        raise NotImplementedError

    def predict_cost(self, rows: GoalTable) -> np.ndarray:
        return self.score(rows)

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        scores = np.asarray(self.score(rows), dtype=float)
        return Choice(row=int(np.argmin(scores)))

    def fit_signature(self) -> Any:
        """A hashable naming the model this (unfitted) learner's ``fit`` makes of a table: equal for
        two learners only if, fitted on the same table, they choose alike and predict alike in
        every situation (e.g. a cost regressor's data-efficient variant truncating at the largest
        cost and its vanilla variant). ``None``, the default: shared with no other learner."""
        return None


# --------------------------------------------------------------------------------------------
# The optional members, read in one place (see the table in the module docstring)
# --------------------------------------------------------------------------------------------
def _member(obj: Any, name: str, default: Any) -> Any:
    # A factory need not subclass the base classes above; what it does not define takes the default.
    return getattr(obj, name, default)


def optimizer_warm_up(factory: Callable[..., Any]) -> Callable[[str], Any] | None:
    """The optimizer's ``warm_up(robot_name)``, or ``None`` when it has none."""
    hook = _member(factory, "warm_up", None)
    return hook if callable(hook) else None


def optimizer_warm_up_parts(factory: Callable[..., Any]) -> tuple[str, ...]:
    """The names of the optimizer's independent ``warm_up`` parts (``()``: one ``warm_up`` only)."""
    parts = _member(factory, "warm_up_parts", ()) if optimizer_warm_up(factory) is not None else ()
    return tuple(str(p) for p in parts or ())


def optimizer_warm_up_numba_only(factory: Callable[..., Any]) -> bool:
    """Whether the optimizer's warm-up does nothing that lasts but fill numba's on-disk cache."""
    return optimizer_warm_up(factory) is not None and bool(_member(factory, "warm_up_numba_only", False))


def check_plugin_params(instance: Any) -> None:
    """Call the plugin instance's ``check_params()`` if it has one (raises ``ValueError``)."""
    hook = _member(instance, "check_params", None)
    if callable(hook):
        hook()


def optimizer_n_waypoints(optimizer: Any) -> int:
    """T of the trajectories an optimizer instance returns (default 64)."""
    return int(_member(optimizer, "n_waypoints", Optimizer.n_waypoints))


def optimizer_params(optimizer: Any, given: Mapping[str, Any]) -> dict[str, Any]:
    """All of an optimizer instance's parameters, defaults included (``get_params(deep=False)``, as
    :class:`Estimator` has it), so a changed default changes the cache key even if the plugin forgot
    to bump its version; without ``get_params`` (or when it raises), the parameters ``given``."""
    get_params = _member(optimizer, "get_params", None)
    if not callable(get_params):
        return dict(given)
    try:
        return dict(get_params(deep=False))  # Estimator's reads it without scikit-learn (_init_params)
    except Exception:  # noqa: BLE001 - a plugin without sklearn-style params keys on what it was given
        return dict(given)


def _init_params(obj: Estimator) -> dict[str, Any]:
    """``obj.get_params(deep=False)`` without importing scikit-learn: the driver keys every run on
    its optimizer's parameters before the experience starts, and every grid point's fit before the
    methods stage starts; importing scikit-learn for that (~0.7 s, ``scipy.stats`` included) held
    up the workers, which import it for the fits anyway.
    BaseEstimator's own rule (``_get_param_names``): the ``__init__`` parameters but ``self`` and
    ``**kwargs``, sorted, each read back as the attribute of that name; a ``*args`` is refused.
    ``tests/core/test_estimator_api.py`` holds it to scikit-learn's for every built-in plugin."""
    import inspect

    init = type(obj).__init__
    init = getattr(init, "deprecated_original", init)
    if init is object.__init__:
        return {}
    names = []
    for p in inspect.signature(init).parameters.values():
        if p.kind == p.VAR_POSITIONAL:
            raise RuntimeError(f"{type(obj).__name__} takes *args: scikit-learn estimators may not")
        if p.name != "self" and p.kind != p.VAR_KEYWORD:
            names.append(p.name)
    return {name: getattr(obj, name) for name in sorted(names)}


def result_extras(result: Any) -> dict[str, Any]:
    """The members of an optimizer's result that a plugin's own result type may lack, with their
    defaults: ``message`` (``""``), ``goal`` (``None``: the trajectory's last row), ``wall_s``
    (``None``: the harness's own clock) and ``cost_history`` (``None``)."""
    return {"message": str(_member(result, "message", "") or ""), "goal": _member(result, "goal", None),
            "wall_s": _member(result, "wall_s", None), "cost_history": _member(result, "cost_history", None)}


def optimizer_version(optimizer: Any) -> str:
    """The optimizer's version, part of every cache key (default ``"0"``)."""
    return str(_member(optimizer, "version", Optimizer.version))


def learner_variants(factory: Callable[..., Any]) -> tuple[str | None, ...]:
    """The variants a learner factory offers (default ``(None,)``: a baseline)."""
    return tuple(_member(factory, "variants", (None,)))


def learner_grid(factory: Callable[..., Any], variant: str | None) -> dict[str, list[Any]]:
    """The hyper-parameter grid the core searches for ``variant`` (default: none)."""
    grid = _member(factory, "hyperparameter_grid", None)
    return dict(grid(variant)) if callable(grid) else {}


def learner_validation_criterion(factory: Callable[..., Any], variant: str | None) -> str:
    """How the core ranks ``variant``'s grid on validation (default ``"loss_over_min"``)."""
    criterion = _member(factory, "validation_criterion", None)
    return str(criterion(variant)) if callable(criterion) else "loss_over_min"


def needs_outcomes(learner: Any) -> bool:
    """Whether ``choose`` receives the outcome columns (the oracle only; default False)."""
    return bool(_member(learner, "needs_outcomes", False))


def predicts_cost(learner: Any) -> bool:
    """Whether the learner's :func:`predict_cost` predicts final costs (default False)."""
    return bool(_member(learner, "predicts_cost", False))


def learner_fit_signature(learner: Any) -> Any:
    """The learner's :meth:`Learner.fit_signature` (default ``None``: its fit is shared with none)."""
    hook = _member(learner, "fit_signature", None)
    return hook() if callable(hook) else None


def learner_declares_fit_signature(factory: Callable[..., Any]) -> bool:
    """Whether a learner factory has a ``fit_signature`` of its own (not :class:`Learner`'s default):
    only then does the core build its learners to ask (an unshared factory is called once per fit)."""
    hook = _member(factory, "fit_signature", None)
    return callable(hook) and hook is not Learner.fit_signature


def predict_cost(learner: Any, rows: GoalTable) -> np.ndarray:
    """Predicted final cost per row: ``learner.predict_cost(rows)``, or its ``score`` without one."""
    predict = _member(learner, "predict_cost", None) or learner.score
    return np.asarray(predict(rows), dtype=float).reshape(-1)
