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
import pickle
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
from sklearn.base import clone

from harness.api import Choice, GoalTable, Learner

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
    0) are present but not features. ``trajectory(run_key)`` returns a (n_waypoints, n_dof) array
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
        variants = getattr(cls_or_factory, "variants", None)
        if variants is None:
            variants = type(cls_or_factory(**params)).variants
        variants = list(variants)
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

        rows = _situations(test, with_outcomes=bool(getattr(est, "needs_outcomes", False)))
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
