"""Conformance checks a learner plugin can run in its own tests.

    from harness.checks import check_learner

    def test_my_learner_conforms():
        check_learner(MyLearner)                 # every variant in MyLearner.variants
        check_learner(MyLearner, variant="vanilla", params={"alpha": 0.1})

``check_learner`` fits on a synthetic :class:`~harness.api.GoalTable` (with failed runs and a
situation in which every run failed) and chooses on unseen situations (one of them with a single
goal), the way the core does, and raises ``AssertionError`` naming the learner, the variant and the
broken rule. :func:`synthetic_goal_table` builds such tables for tests with known answers.
"""

from __future__ import annotations

import copy
import functools
import pickle
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
from sklearn.base import clone

from harness.api import Choice, GoalTable, Learner, learner_variants, needs_outcomes

_ALL = object()
N_YAW = 16

CostFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]


def synthetic_goal_table(
    n_situations: int = 20,
    goals: tuple[int, int] = (5, 12),
    n_features: int = 4,
    *,
    cost: CostFunction | None = None,
    weights: np.ndarray | None = None,
    noise: float = 0.0,
    failed_rate: float = 0.0,
    all_failed_situations: int = 0,
    single_goal_situations: int = 0,
    split: str = "train",
    seed: int = 0,
    n_waypoints: int = 8,
    n_dof: int = 7,
) -> GoalTable:
    """A goal table shaped like the pipeline's, with costs from a known function of the features.

    Each situation has between ``goals[0]`` and ``goals[1]`` goals on a 16-sample yaw circle (a random
    subset, as if the others were dropped), standard-normal features ``x0 .. x{d-1}`` (the
    ``feature_columns``), a 4-dimensional descriptor ``desc_0 .. desc_3`` and a scene difficulty
    ``base = 10 + 2 |desc_0|``. The final cost is ``cost(X, base)`` (default
    ``base + X @ weights``, weights ``[1, -0.7, 0.5, 0.3, ...]``) plus Gaussian ``noise``.
    ``failed_rate`` of the runs get status ``"diverged"`` and a NaN cost; the first
    ``all_failed_situations`` situations fail everywhere (status ``"error"``); the last
    ``single_goal_situations`` have one goal. Heuristic columns ``start_goal_distance``,
    ``straight_line_obstacle_cost`` and ``goal_obstacle_cost`` (non-negative, about half the goals
    0) are present but not features; every feature and heuristic column also comes as
    ``raw_<column>``, as in the pipeline's tables. ``trajectory(run_key)`` returns a (n_waypoints, n_dof) array
    unique to the run. The frame's index is shuffled labels, not 0..N-1, so label/position mix-ups
    show.
    """
    rng = np.random.default_rng(seed)
    if weights is None:
        weights = np.array([1.0, -0.7, 0.5, 0.3, -0.2, 0.1, 0.05, -0.05][:n_features])
        if len(weights) < n_features:
            weights = np.concatenate([weights, np.full(n_features - len(weights), 0.02)])
    weights = np.asarray(weights, dtype=float)
    parts = []
    for s in range(n_situations):
        k = 1 if s >= n_situations - single_goal_situations else int(rng.integers(goals[0], goals[1] + 1))
        yaw_index = np.sort(rng.choice(N_YAW, size=min(k, N_YAW), replace=False))
        desc = rng.normal(size=4)
        parts.append(pd.DataFrame({
            "situation_id": f"{split}/{s}",
            "split": split,
            "yaw_index": yaw_index,
            "yaw": 2 * np.pi * yaw_index / N_YAW,
            **{f"desc_{i}": desc[i] for i in range(4)},
            "base": 10.0 + 2.0 * abs(desc[0]),
        }))
    frame = pd.concat(parts, ignore_index=True)
    n = len(frame)
    X = rng.normal(size=(n, n_features))
    for i in range(n_features):
        frame[f"x{i}"] = X[:, i]
    base = frame.pop("base").to_numpy()
    values = base + X @ weights if cost is None else np.asarray(cost(X, base), dtype=float)
    values = values + noise * rng.normal(size=n)
    status = np.full(n, "converged", dtype=object)
    failed = rng.random(n) < failed_rate
    situation = frame["situation_id"].to_numpy()
    all_failed = np.isin(situation, [f"{split}/{s}" for s in range(all_failed_situations)])
    status[failed] = "diverged"
    status[all_failed] = "error"
    values = np.where(failed | all_failed, np.nan, values)
    frame["cost"] = values
    frame["status"] = status
    frame["collision_free"] = ~(failed | all_failed)
    frame["run_key"] = [f"{sid}#{k}" for sid, k in zip(situation, frame["yaw_index"])]
    frame["start_goal_distance"] = rng.uniform(0.5, 3.0, size=n)
    frame["straight_line_obstacle_cost"] = rng.exponential(1.0, size=n)
    frame["goal_obstacle_cost"] = np.where(rng.random(n) < 0.5, 0.0, rng.exponential(0.2, size=n))
    # the pipeline keeps every column before adaptation as raw_<column> (heuristics rank by those)
    for col in [f"x{i}" for i in range(n_features)] + ["start_goal_distance", "straight_line_obstacle_cost",
                                                         "goal_obstacle_cost"]:
        frame[f"raw_{col}"] = frame[col].to_numpy(dtype=float)
    frame.index = rng.permutation(n) + 1000

    trajectories = {
        key: np.linspace(0.0, 1.0, n_waypoints)[:, None] * (np.arange(1, n_dof + 1) + j / 100.0)
        for j, key in enumerate(frame["run_key"])
    }

    def trajectory(run_key: str) -> np.ndarray:
        return trajectories[run_key].copy()

    return GoalTable(frame, tuple(f"x{i}" for i in range(n_features)), trajectory)


_HIDDEN_HINT = (" (at test time the rows carry no outcome columns — cost, status, run_key ... — "
                "unless the class sets needs_outcomes = True)")


def _fail(where: str, message: str) -> None:
    raise AssertionError(f"{where}: {message}")


def _call(where: str, what: str, hint: str, fn: Callable[..., Any], *args: Any) -> Any:
    """Call a learner method; any exception it raises is a contract failure, reported as one."""
    try:
        return fn(*args)
    except AssertionError:
        raise
    except Exception as exc:  # noqa: BLE001 - a third-party learner may raise anything
        _fail(where, f"{what} raised {type(exc).__name__}: {exc}{hint}")


def _same_choice(a: Choice, b: Choice) -> bool:
    if a.row != b.row:
        return False
    if (a.init_trajectory is None) != (b.init_trajectory is None):
        return False
    if (a.probabilities is None) != (b.probabilities is None):
        return False
    if a.probabilities is not None and not np.array_equal(a.probabilities, b.probabilities):
        return False
    return a.init_trajectory is None or np.array_equal(a.init_trajectory, b.init_trajectory)


def _params_equal(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a.keys() != b.keys():
        return False
    for k, x in a.items():
        y = b[k]
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif x is not y and x != y:
            return False
    return True


def _situations(table: GoalTable, with_outcomes: bool) -> list[GoalTable]:
    out = []
    for _, sub in table.groups():
        sub = GoalTable(sub.frame.reset_index(drop=True), sub.feature_columns, None, sub.extras)
        out.append(sub if with_outcomes else sub.without_outcomes())
    return out


def _run_choices(est: Learner, rows: list[GoalTable], seed: int, where: str):
    """Score and choose on every situation; check the shapes and the Choice contract."""
    choices, scores = [], []
    for i, sub in enumerate(rows):
        before = sub.frame.copy(deep=True)
        n = len(sub.frame)
        try:
            s = est.score(sub)
        except NotImplementedError:
            s = None  # score is optional for methods that do not rank goals (nearest neighbour)
        except Exception as exc:  # noqa: BLE001 - a third-party learner may raise anything
            _fail(where, f"score raised {type(exc).__name__}: {exc}{_HIDDEN_HINT}")
        if s is not None:
            s = np.asarray(s, dtype=float)
            if s.shape != (n,):
                _fail(where, f"score returned shape {s.shape} for {n} rows; expected ({n},)")
            if np.isnan(s).any():
                _fail(where, "score returned NaN (lower must mean better for every row)")
        choice = _call(where, "choose", _HIDDEN_HINT, est.choose, sub, np.random.default_rng([seed, i]))
        if not isinstance(choice, Choice):
            _fail(where, f"choose must return harness.api.Choice, got {type(choice).__name__}")
        if sum(x is not None for x in (choice.row, choice.init_trajectory, choice.probabilities)) != 1:
            _fail(where, "a Choice sets exactly one of row, init_trajectory and probabilities")
        if choice.probabilities is not None:
            p = np.asarray(choice.probabilities, dtype=float)
            if p.shape != (n,) or not np.isfinite(p).all() or (p < 0).any() or not np.isclose(p.sum(), 1.0):
                _fail(where, f"Choice.probabilities must be {n} non-negative numbers summing to 1")
        elif choice.row is not None:
            if not isinstance(choice.row, (int, np.integer)) or isinstance(choice.row, bool):
                _fail(where, f"Choice.row must be an int, got {type(choice.row).__name__}")
            if not 0 <= choice.row < n:
                _fail(where, f"Choice.row={choice.row} is not a position in the {n} rows passed to choose")
        else:
            traj = choice.init_trajectory
            if not isinstance(traj, np.ndarray) or traj.ndim != 2 or not np.isfinite(traj).all():
                _fail(where, "Choice.init_trajectory must be a finite (T, n) numpy array")
        try:
            pd.testing.assert_frame_equal(sub.frame, before)
        except AssertionError:
            _fail(where, "score/choose modified the rows' frame")
        choices.append(choice)
        scores.append(s)
    return choices, scores


def check_learner(
    cls_or_factory: Callable[..., Learner],
    variant: Any = _ALL,
    params: dict[str, Any] | None = None,
    *,
    seed: int = 0,
) -> list[Any]:
    """Check that a learner honours the :class:`harness.api.Learner` contract.

    Parameters
    ----------
    cls_or_factory
        The learner class, or the factory registered for it (``factory(variant=..., **params)``).
    variant
        One variant to check; by default every entry of the class's ``variants``.
    params
        Extra constructor parameters.
    seed
        Seed of the synthetic tables and of the ``rng`` passed to ``choose``.

    Checks, per variant: the object is a ``Learner``; ``__init__`` stores its parameters verbatim
    (``sklearn.base.clone`` and a ``get_params``/``set_params`` round trip); ``hyperparameter_grid``
    names real parameters with non-empty value lists; ``fit`` returns ``self``, sets at least one
    fitted attribute, and every attribute it sets ends in ``_``; ``fit`` copes with failed runs and
    a situation where every run failed; ``score`` gives one non-NaN number per row; ``choose``
    returns a valid :class:`~harness.api.Choice` for unseen situations (outcomes hidden unless
    ``needs_outcomes``), including a single-goal one; neither modifies its input frames; two fits
    give identical scores and choices (refit and fresh instance), and so does the fitted learner
    after a pickle round trip (the core may ship it to worker processes); every grid end point fits.

    Returns the variants checked. Raises ``AssertionError`` on the first broken rule.
    """
    params = dict(params or {})
    name = getattr(cls_or_factory, "__name__", repr(cls_or_factory))
    if variant is _ALL:
        variants = list(learner_variants(cls_or_factory))  # what the core offers a suite
    else:
        variants = [variant]

    train = synthetic_goal_table(24, failed_rate=0.1, all_failed_situations=1, noise=0.05, seed=seed)
    test = synthetic_goal_table(6, failed_rate=0.1, single_goal_situations=1, noise=0.05, split="test",
                                seed=seed + 1)
    for v in variants:
        where = f"{name} (variant={v!r})"
        est = cls_or_factory(variant=v, **params)
        if not isinstance(est, Learner):
            _fail(where, f"must be a harness.api.Learner, got {type(est).__name__}")
        p = est.get_params(deep=False)
        if "variant" in p and p["variant"] != v:
            _fail(where, f"__init__ must store variant verbatim; get_params()['variant'] = {p['variant']!r}")
        # sklearn raises RuntimeError when __init__ alters a parameter
        twin = _call(where, "sklearn.base.clone", "; __init__ must only store its keyword arguments", clone, est)
        if not _params_equal(twin.get_params(deep=False), p):
            _fail(where, "clone(estimator).get_params() differs from get_params()")
        if est.set_params(**p) is not est or not _params_equal(est.get_params(deep=False), p):
            _fail(where, "set_params(**get_params()) must return self and change nothing")

        grid = type(est).hyperparameter_grid(v)
        if not isinstance(grid, dict):
            _fail(where, f"hyperparameter_grid must return a dict, got {type(grid).__name__}")
        for key, values in grid.items():
            if key not in p:
                _fail(where, f"hyperparameter_grid names {key!r}, which is not a constructor parameter")
            if not isinstance(values, (list, tuple)) or len(values) == 0:
                _fail(where, f"hyperparameter_grid[{key!r}] must be a non-empty list of values")

        train_before = train.frame.copy(deep=True)
        attrs_before = set(vars(est))
        fitted = _call(where, "fit", " (the table has failed runs with NaN costs and a situation where every "
                       "run failed)", est.fit, train)
        if fitted is not est:
            _fail(where, "fit must return self")
        try:
            pd.testing.assert_frame_equal(train.frame, train_before)
        except AssertionError:
            _fail(where, "fit modified the training table's frame")
        new = set(vars(est)) - attrs_before
        bad = sorted(a for a in new if not a.endswith("_") and not a.startswith("_"))
        if bad:
            _fail(where, f"fit set attribute(s) {bad} that do not end in '_' (fitted state must)")
        if not any(a.endswith("_") and not a.startswith("_") for a in new):
            _fail(where, "fit must set at least one public fitted attribute ending in '_'")
        if not _params_equal(est.get_params(deep=False), p):
            _fail(where, "fit changed a constructor parameter")

        rows = _situations(test, with_outcomes=needs_outcomes(est))
        choices, scores = _run_choices(est, rows, seed, where)

        refit_choices, refit_scores = _run_choices(copy.deepcopy(est).fit(train), rows, seed, where)
        fresh_choices, fresh_scores = _run_choices(cls_or_factory(variant=v, **params).fit(train), rows, seed, where)
        blob = _call(where, "pickling the fitted learner", "", pickle.dumps, est)
        restored = _call(where, "unpickling the fitted learner", "", pickle.loads, blob)
        pickled_choices, pickled_scores = _run_choices(restored, rows, seed, where)
        for label, other_c, other_s in (("a refit", refit_choices, refit_scores),
                                         ("a fresh instance", fresh_choices, fresh_scores),
                                         ("the unpickled learner", pickled_choices, pickled_scores)):
            for a, b in zip(scores, other_s):
                if (a is None) != (b is None) or (a is not None and not np.array_equal(a, b, equal_nan=True)):
                    _fail(where, f"not deterministic: {label} gave different scores on the same data")
            if not all(_same_choice(a, b) for a, b in zip(choices, other_c)):
                _fail(where, f"not deterministic: {label} gave different choices with the same rng")

        for pick in (0, -1):
            setting = {key: values[pick] for key, values in grid.items()}
            if setting:
                tuned = clone(est).set_params(**setting)
                _call(where, f"fit with grid setting {setting}", "", tuned.fit, train)
                _run_choices(tuned, rows[:2], seed, f"{where} with {setting}")
    return variants


# --------------------------------------------------------------------------------------------
# A small real world, for optimizer and feature checks (and a plugin author's unit tests)
# --------------------------------------------------------------------------------------------
def example_situation(robot: str = "panda", clutter: bool = True):
    """A fixed table-top situation: the bottle at (0.46, 0.05) on the default table and, with
    ``clutter``, one box beside it, the robot starting at its nominal configuration."""
    from harness.world.robot import load_robot
    from harness.world.scene import Box, Cylinder
    from harness.world.situations import Situation

    model = load_robot(robot)
    obstacles = (Box((0.06, 0.06, 0.2), (0.46, -0.12, 0.3)),) if clutter else ()
    return Situation(split="example", index=0, robot=robot, start=tuple(float(x) for x in model.nominal),
                     table=Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1)),
                     target=Cylinder(0.03, 0.2, (0.46, 0.05, 0.3)), obstacles=obstacles)


def example_goal_set(situation=None, n_yaw: int = 8):
    """The situation's goal set (real IK; yaw samples ``n_yaw``; :func:`example_situation` by default)."""
    return _goal_set(situation or example_situation(), n_yaw)


@functools.lru_cache(maxsize=8)
def _goal_set(situation, n_yaw: int):
    # IK costs about a second; checks of several plugins share one solution per situation
    from harness.world.goalset import build_goal_set
    from harness.world.robot import load_robot

    robot = load_robot(situation.robot)
    return build_goal_set(robot, situation.scene(), np.asarray(situation.start, dtype=float), n_yaw=n_yaw,
                          ik_restarts=3)


def example_problem(robot: str = "panda", goal_set: bool = True, goal: int = 0):
    """A :class:`~harness.api.Problem` of :func:`example_situation`: towards its ``goal``-th goal,
    constrained to the grasp region (Goal Set CHOMP) when ``goal_set``, else with a fixed goal."""
    from harness.api import Problem
    from harness.world.robot import load_robot

    situation = example_situation(robot)
    goals = example_goal_set(situation)
    if not goals.goals:
        raise RuntimeError(f"the example situation of {robot!r} has no reachable goal")
    g = goals.goals[min(goal, len(goals.goals) - 1)]
    return Problem(load_robot(robot), situation.scene(), np.asarray(situation.start, dtype=float),
                   np.asarray(g.q, dtype=float), goals.region if goal_set else None)


def example_feature_context(robot: str = "panda", n_waypoints: int = 16):
    """A :class:`~harness.api.FeatureContext` of :func:`example_situation` (every kept goal)."""
    from harness.api import FeatureContext
    from harness.features import straight_lines
    from harness.world.robot import load_robot

    situation = example_situation(robot)
    goals = example_goal_set(situation)
    lines = straight_lines(np.asarray(situation.start, dtype=float), goals.configurations(), n_waypoints)
    return FeatureContext(situation=situation, robot=load_robot(robot), scene=situation.scene(), goal_set=goals,
                          straight_lines=lines)


def _estimator_round_trip(where: str, est: Any) -> None:
    """``__init__`` stores its keyword arguments verbatim (clone and set_params round trip)."""
    if not hasattr(est, "get_params"):
        return
    p = est.get_params(deep=False)
    twin = _call(where, "sklearn.base.clone", "; __init__ must only store its keyword arguments", clone, est)
    if not _params_equal(twin.get_params(deep=False), p):
        _fail(where, "clone(estimator).get_params() differs from get_params()")


# --------------------------------------------------------------------------------------------
# Optimizers
# --------------------------------------------------------------------------------------------
def _check_result(where: str, result: Any, problem, n_waypoints: int, fixed_goal: bool) -> None:
    from harness.api import FAILED_STATUSES, STATUSES, OptimizerResult

    if not isinstance(result, OptimizerResult):
        _fail(where, f"solve must return harness.api.OptimizerResult, got {type(result).__name__}")
    if result.status not in STATUSES:
        _fail(where, f"status {result.status!r} is not one of {', '.join(STATUSES)}")
    if result.status in FAILED_STATUSES and result.status != "collision":
        _fail(where, f"solve failed on a small reachable problem: {result.status}: {result.message}")
    n = problem.robot.n_dof
    traj = np.asarray(result.trajectory)
    if traj.shape != (n_waypoints, n):
        _fail(where, f"trajectory has shape {traj.shape}; expected (n_waypoints, n_dof) = ({n_waypoints}, {n})")
    if not np.isfinite(traj).all():
        _fail(where, "trajectory is not finite")
    if not np.allclose(traj[0], problem.start, atol=1e-9):
        _fail(where, "trajectory[0] must be problem.start")
    goal = np.asarray(result.goal, dtype=float)
    if goal.shape != (n,) or not np.allclose(goal, traj[-1], atol=1e-9):
        _fail(where, "goal must be the final configuration trajectory[-1]")
    if fixed_goal and not np.allclose(traj[-1], problem.goal, atol=1e-6):
        _fail(where, "with problem.region None the goal is fixed: trajectory[-1] must be problem.goal")
    cost, prior, obstacle = float(result.cost), float(result.cost_prior), float(result.cost_obstacle)
    if not (np.isfinite(cost) and cost > 0):
        _fail(where, f"cost must be positive and finite (the benchmark divides by it), got {cost!r}")
    if not (prior > 0 and obstacle >= 0):
        _fail(where, f"cost_prior must be positive and cost_obstacle non-negative, got {prior!r}, {obstacle!r}")
    if not np.isclose(cost, prior + obstacle, rtol=1e-9, atol=1e-12):
        _fail(where, f"cost ({cost!r}) must equal cost_prior + cost_obstacle ({prior + obstacle!r})")
    if not isinstance(result.collision_free, (bool, np.bool_)):
        _fail(where, f"collision_free must be a bool, got {type(result.collision_free).__name__}")
    if result.status == "collision" and result.collision_free:
        _fail(where, "status 'collision' with collision_free True")
    if not isinstance(result.iterations, (int, np.integer)) or result.iterations < 0:
        _fail(where, f"iterations must be a non-negative int, got {result.iterations!r}")
    if not (np.isfinite(result.wall_s) and result.wall_s >= 0):
        _fail(where, f"wall_s must be a non-negative number of seconds, got {result.wall_s!r}")


def check_optimizer(cls_or_factory: Callable[..., Any], params: dict[str, Any] | None = None, *,
                    robot: str = "panda", goal_set: bool | None = None, warm_up: bool = True) -> Any:
    """Check that an optimizer honours the :class:`harness.api.Optimizer` contract on a small real
    problem (:func:`example_problem`; keep ``params`` cheap, e.g. few iterations and waypoints).

    Checks: ``__init__`` stores its parameters verbatim (clone round trip); ``version`` is a string;
    the declared ``warm_up(robot_name)``, if any, runs (``warm_up=False`` skips it); ``solve`` returns
    an :class:`~harness.api.OptimizerResult` whose trajectory has ``n_waypoints`` rows, starts at the
    start and ends at ``goal``, whose cost is positive and equals ``cost_prior + cost_obstacle``,
    whose status is known and not failed, and whose ``collision_free`` agrees with a ``collision``
    status; ``solve`` neither modifies the problem nor depends on anything but it (two solves give
    the same result; ``random_state`` is fixed when the optimizer has one); ``init`` (a trajectory of
    ``n_waypoints`` rows) is accepted. ``goal_set`` chooses the problem: with the grasp region
    (``True``), a fixed goal (``False``), or both (``None``, the default).

    Returns the optimizer instance. Raises ``AssertionError`` naming the broken rule.
    """
    from harness.api import optimizer_n_waypoints, optimizer_version, optimizer_warm_up

    params = dict(params or {})
    name = getattr(cls_or_factory, "__name__", repr(cls_or_factory))
    where = f"{name}({', '.join(f'{k}={v!r}' for k, v in params.items())})"
    opt = _call(where, "the factory", "", lambda: cls_or_factory(**params))
    if "random_state" in (opt.get_params(deep=False) if hasattr(opt, "get_params") else {}):
        if opt.get_params(deep=False)["random_state"] is None:
            opt.set_params(random_state=0)  # the harness sets it from the run key
    _estimator_round_trip(where, opt)
    if not isinstance(optimizer_version(opt), str) or not optimizer_version(opt):
        _fail(where, "version must be a non-empty string (it is part of every cache key)")
    hook = optimizer_warm_up(cls_or_factory)
    if hook is not None and warm_up:
        _call(where, "warm_up", "", hook, robot)
    T = optimizer_n_waypoints(opt)
    for constrained in ((True, False) if goal_set is None else (bool(goal_set),)):
        problem = example_problem(robot, goal_set=constrained)
        label = f"{where} on the {'goal-set' if constrained else 'fixed-goal'} example problem"
        start, goal = problem.start.copy(), problem.goal.copy()
        result = _call(label, "solve", "", opt.solve, problem)
        _check_result(label, result, problem, T, fixed_goal=not constrained)
        if not (np.array_equal(problem.start, start) and np.array_equal(problem.goal, goal)):
            _fail(label, "solve modified problem.start or problem.goal")
        again = _call(label, "solve (again)", "", opt.solve, problem)
        if not (np.array_equal(again.trajectory, result.trajectory) and again.cost == result.cost):
            _fail(label, "not deterministic: a second solve of the same problem gave a different result")
        init = np.asarray(result.trajectory, dtype=float).copy()
        from_init = _call(label, "solve(init=...)", "", opt.solve, problem, init)
        _check_result(f"{label}, from init", from_init, problem, T, fixed_goal=not constrained)
    return opt


# --------------------------------------------------------------------------------------------
# Features
# --------------------------------------------------------------------------------------------
def check_feature(cls_or_factory: Callable[..., Any], params: dict[str, Any] | None = None, *,
                  robot: str = "panda", n_waypoints: int = 16) -> dict[str, np.ndarray]:
    """Check that a feature plugin honours the :class:`harness.api.Feature` contract on a real
    situation (:func:`example_feature_context`).

    Checks: ``__init__`` stores its parameters verbatim; ``columns`` is a non-empty tuple of distinct
    names, none reserved (identity, outcome or a reserved prefix); ``compute`` returns exactly the
    declared columns, one finite number per kept goal (what the core's feature table accepts); it
    does not modify the context; it is deterministic; it is per goal (with the goals in reverse
    order the values come back reversed); and it copes with a situation of a single goal.

    Returns the computed columns. Raises ``AssertionError`` naming the broken rule.
    """
    import dataclasses

    from harness.api import FeatureContext, reserved_column
    from harness.errors import BadInputError
    from harness.features import compute_situation_features

    params = dict(params or {})
    name = getattr(cls_or_factory, "__name__", repr(cls_or_factory))
    where = f"{name}({', '.join(f'{k}={v!r}' for k, v in params.items())})"
    feature = _call(where, "the factory", "", lambda: cls_or_factory(**params))
    _estimator_round_trip(where, feature)
    columns = getattr(feature, "columns", None)
    if not isinstance(columns, tuple) or not columns or not all(isinstance(c, str) for c in columns):
        _fail(where, f"columns must be a non-empty tuple of column names, got {columns!r}")
    if len(set(columns)) != len(columns):
        _fail(where, f"columns names a column twice: {columns}")
    reserved = [c for c in columns if reserved_column(c)]
    if reserved:
        _fail(where, f"columns {reserved} are reserved (identity, outcome or prefix): outcomes are never features")

    context = example_feature_context(robot, n_waypoints)
    n_goals = len(context.goal_set.goals)
    lines = context.straight_lines.copy()
    values = _call(where, "compute", "", feature.compute, context)
    if not np.array_equal(context.straight_lines, lines):
        _fail(where, "compute modified context.straight_lines")
    try:
        table = compute_situation_features(context.situation, context.robot, context.scene, context.goal_set,
                                           [(name, feature)], n_waypoints)
    except BadInputError as exc:
        _fail(where, str(exc))
    out = {c: table[c].to_numpy(dtype=float) for c in columns}
    if set(values) != set(columns):
        _fail(where, f"compute returned {sorted(values)}; it must return exactly its columns {list(columns)}")
    for c in columns:
        if not np.array_equal(np.asarray(values[c], dtype=float), out[c]):
            _fail(where, f"not deterministic: column {c!r} differs between two computes of one situation")

    order = slice(None, None, -1)
    goals = dataclasses.replace(context.goal_set, goals=list(context.goal_set.goals)[order])
    reversed_context = FeatureContext(context.situation, context.robot, context.scene, goals, lines[order])
    flipped = _call(where, "compute (goals reversed)", "", feature.compute, reversed_context)
    for c in columns:
        if not np.allclose(np.asarray(flipped[c], dtype=float), out[c][order], rtol=1e-9, atol=1e-12):
            _fail(where, f"column {c!r} is not per goal: with the goals reversed its values are not reversed")

    if n_goals > 1:
        one = dataclasses.replace(context.goal_set, goals=list(context.goal_set.goals)[:1])
        single = _call(where, "compute (one goal)", "", feature.compute,
                       FeatureContext(context.situation, context.robot, context.scene, one, lines[:1]))
        for c in columns:
            if np.asarray(single[c], dtype=float).shape != (1,):
                _fail(where, f"column {c!r}: a situation with one goal needs one value")
    return out
