"""The evaluation protocol: fit on train, tune on validation, choose on test, score (docs/design.md §5).

Per test situation the metric is the paper's loss over the minimum (§4.3, Fig. 9 left),

    loss = 100 · (U_chosen − U_min) / U_min,

with ``U_min`` the best final cost over the *usable* goals of that situation (the optimizer started
from the straight line to each goal): a run is usable when its status is not in
:data:`harness.api.FAILED_STATUSES` (``collision`` is one), its cost is finite and, when the table has
the column, ``collision_free`` is true (issue 14 item 2: a collision is a failure). A method either names a row (a goal: its cost is looked up in the
experience table) or hands back an initial trajectory, which a :data:`Runner` optimises in the
test situation (the nearest-neighbour baseline, §4.1); such a run may beat ``U_min`` and its
negative loss is reported as it is.

Failures are never dropped silently:

* a chosen run that is not usable (failed status, non-finite cost, or a colliding final trajectory)
  is scored as the situation's *worst* usable (collision-free) goal and flagged (``failed``, with a
  note saying why);
* a situation without a usable run has no ``U_min``: it is kept in the choices table with
  ``excluded=True`` and counted (per experiment: ``excluded_no_collision_free``), but it cannot enter
  the mean;
* a choice that is a distribution over the rows (``Choice.probabilities``, the ``random`` baseline)
  is scored by its exact expected loss, ``Σ_i p_i · loss_i`` (each unusable row counting as the
  worst usable goal); its ``chosen_yaw_index`` is :data:`EXPECTATION`.

The validation search (issue 7 item 2, issue 15 item 3) is the core's, not the learners': its
scoring lives here, its fits (as executor tasks) in :mod:`harness.methods_stage`. Every
combination of the learner's declared grid (``Learner.hyperparameter_grid``) is fitted on train and
scored on validation by the learner's declared criterion (``Learner.validation_criterion``):

* ``"loss_over_min"`` (the default) — mean loss over min of its choices on validation;
* ``"low_cost_fit_error"`` (the data-efficient regressors, paper Fig. 6 right) — root-mean-square
  error of the predicted cost (``score``) against the actual cost on the low- and medium-cost
  validation examples: the usable validation rows whose cost is at most the
  :data:`LOW_MEDIUM_QUANTILE` (2/3) quantile of all usable validation costs (the cheapest two
  thirds; the expensive third is what truncation deliberately stops fitting).

The lowest criterion value wins (ties: the first in grid order); it is refitted on train and used
on test. Every combination's curve entry records both numbers. The validation and test
situations are prepared once per experiment (:func:`_prepare_validation`,
:class:`ScoringSituation`) and a chosen row is scored from arrays, without building a choices table
per combination (the same numbers as :func:`choose_all` and :func:`mean_loss`, which score one
fitted learner in this process).
"""

from __future__ import annotations

import itertools
import logging
import time
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from harness.api import FAILED_STATUSES, Choice, GoalTable, needs_outcomes, predict_cost, predicts_cost

Runner = Callable[[str, np.ndarray], dict]
"""``runner(situation_id, init_trajectory) -> {"cost", "collision_free", "status", "run_key"}``
(optionally ``"wall_s"``): run the suite's optimizer in that situation from the given trajectory."""


class BatchRunner:
    """A :data:`Runner` that can also optimise from many trajectories at once.

    The pipeline's runner is one (:class:`harness.pipeline._StoreRunner`): all of a method's
    trajectory choices go into one experience build, which the run's executor spreads over its
    workers, where runs one at a time would keep one worker busy and the others idle.
    """

    def run_many(self, requests: Sequence[tuple[str, np.ndarray]]) -> list[dict]:
        """One result (as the :data:`Runner` returns it) per ``(situation_id, init_trajectory)``, in order."""
        raise NotImplementedError

    def __call__(self, situation_id: str, init_trajectory: np.ndarray) -> dict:
        return self.run_many([(situation_id, init_trajectory)])[0]


def runs_optimizer(choice: Choice) -> bool:
    """Whether scoring ``choice`` runs the optimizer: a trajectory to start from, with neither a
    row nor a distribution (which :func:`score_prepared` reads first)."""
    return choice.probabilities is None and choice.row is None and choice.init_trajectory is not None


def runs_ahead(runner: Runner | None, choices: Sequence[tuple[str, Choice]]) -> Runner | None:
    """``runner``, with the runs the ``(situation_id, choice)`` pairs' trajectories ask for done up
    front in one batch when it is a :class:`BatchRunner`; those are then served from the batch (the
    same results: every run is determined by its spec), anything else goes to ``runner``."""
    if not isinstance(runner, BatchRunner):
        return runner
    requests = [(sid, np.asarray(c.init_trajectory, dtype=float)) for sid, c in choices if runs_optimizer(c)]
    if not requests:
        return runner
    done = {(sid, init.tobytes()): out for (sid, init), out in zip(requests, runner.run_many(requests), strict=True)}

    def served(situation_id: str, init_trajectory: np.ndarray) -> dict:
        out = done.get((situation_id, np.asarray(init_trajectory, dtype=float).tobytes()))
        return runner(situation_id, init_trajectory) if out is None else out

    return served


Factory = Callable[..., Any]

log = logging.getLogger("harness.evaluation")
CHOICE_COLUMNS = (
    "situation_id", "chosen_yaw_index", "chosen_cost", "min_cost", "loss_over_min_pct", "best",
    "collision_free", "status", "failed", "excluded", "choose_ms", "run_wall_s", "run_key", "note",
    "situation_key", "replication",
)
GOAL_COUNT_COLUMNS = ("method", "variant", "n_goals", "predicted_min_cost", "true_min_cost", "n_situations")
TRAJECTORY_INIT = -1  # chosen_yaw_index of a choice that is a trajectory, not a goal
EXPECTATION = -2  # chosen_yaw_index of a choice scored as an expectation over the goals
LOW_MEDIUM_QUANTILE = 2.0 / 3.0  # "low and medium cost" validation examples (paper Fig. 6 right)
CRITERIA = ("loss_over_min", "low_cost_fit_error")
NO_USABLE_RUN = "no collision-free run"  # start of the note of such an excluded situation


# --------------------------------------------------------------------------------------------
# Metric
# --------------------------------------------------------------------------------------------
def loss_over_min_pct(chosen_cost: float, min_cost: float) -> float:
    """Percentage loss of the chosen final cost over the best one, ``100 (U_c − U_min) / U_min``.

    The paper's metric (§4.2–4.3, Fig. 8 and 9). ``U_min`` must be positive: CHOMP's smoothness
    prior makes every trajectory that moves have a positive cost.
    """
    chosen, best = float(chosen_cost), float(min_cost)
    if not np.isfinite(best) or best <= 0.0:
        raise ValueError(f"loss over min needs a positive, finite minimum cost, got {best!r}")
    if not np.isfinite(chosen):
        raise ValueError(f"loss over min needs a finite chosen cost, got {chosen!r}")
    return 100.0 * (chosen - best) / best


def situation_rng(seed: int, situation_id: str, *extra: int) -> np.random.Generator:
    """The generator a method gets for one situation: independent of order, process and method."""
    key = [int(seed), zlib.crc32(str(situation_id).encode("utf-8")), *map(int, extra)]
    return np.random.default_rng(np.random.SeedSequence(key))


def usable_runs(frame: pd.DataFrame) -> np.ndarray:
    """Usable runs: not failed, finite cost, and collision-free when the table says (the runs
    U_min is taken over, docs/design.md §9; the noise floor and tools/goal_spread.py use it too)."""
    status = frame["status"].astype(str).to_numpy()
    cost = frame["cost"].to_numpy(dtype=float)
    ok = ~np.isin(status, list(FAILED_STATUSES)) & np.isfinite(cost)
    if "collision_free" in frame.columns:
        ok &= np.array([as_bool(v) for v in frame["collision_free"]], dtype=bool)
    return ok


def as_bool(value: Any) -> bool:
    """A flag from a table cell: bools, 0/1 and the strings CSV round trips produce."""
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1", "yes")
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return False
    return bool(value)


def _result_row(situation_id: str, **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = {
        "situation_id": situation_id, "chosen_yaw_index": TRAJECTORY_INIT, "chosen_cost": np.nan,
        "min_cost": np.nan, "loss_over_min_pct": np.nan, "best": False, "collision_free": False,
        "status": "", "failed": False, "excluded": False, "choose_ms": np.nan, "run_wall_s": np.nan,
        "run_key": "", "note": "", "situation_key": "", "replication": 0,
    }
    row.update(values)
    return row


def exclusion_reason(frame: pd.DataFrame) -> str | None:
    """Why a situation cannot be scored (no usable goal, or a non-positive minimum), else None."""
    ok = usable_runs(frame)
    if not ok.any():
        return (f"{NO_USABLE_RUN}: every goal's run failed or collides ({len(frame)} goals): no minimum "
                "cost, excluded from the metric")
    best = float(frame["cost"].to_numpy(dtype=float)[ok].min())
    if best <= 0.0:
        return f"minimum cost {best!r} is not positive: loss over min undefined, excluded from the metric"
    return None


@dataclass
class ScoringSituation:
    """What scoring any choice in one situation needs, worked out once (every method of an
    experiment is scored on the same test situations): its rows with outcomes, content key,
    exclusion reason, usable mask, costs, minimum and worst usable cost."""

    situation_id: str
    frame: pd.DataFrame
    key: str
    reason: str | None
    ok: np.ndarray
    costs: np.ndarray
    min_cost: float = np.nan
    worst: float = np.nan
    # the cells a chosen row is scored from, column by column (``frame[c].tolist()``, the values
    # ``frame.iloc[r][c]`` holds): every method picks rows of the same situations, and a pandas row
    # costs ~0.1 ms to cut out, ~0.3 s of the driver's time per fig9_main methods stage
    cells: dict[str, list] = field(default_factory=dict)

    @classmethod
    def of(cls, situation_id: str, frame: pd.DataFrame) -> ScoringSituation:
        reason = exclusion_reason(frame)
        ok = usable_runs(frame)
        costs = frame["cost"].to_numpy(dtype=float)
        if reason is not None:
            return cls(situation_id, frame, _situation_key(frame), reason, ok, costs)
        cells = {c: frame[c].tolist() for c in _SCORED_CELLS if c in frame.columns}
        return cls(situation_id, frame, _situation_key(frame), None, ok, costs,
                   float(costs[ok].min()), float(costs[ok].max()), cells)


_SCORED_CELLS = ("yaw_index", "cost", "status", "collision_free", "wall_s", "run_key")


def score_choice(situation_id: str, frame: pd.DataFrame, choice: Choice, runner: Runner | None) -> dict:
    """Score one method's choice in one situation (``frame``: that situation's rows, with outcomes).

    Returns one row of the choices table (:data:`CHOICE_COLUMNS` without ``choose_ms``).
    """
    return score_prepared(ScoringSituation.of(situation_id, frame), choice, runner)


def score_prepared(s: ScoringSituation, choice: Choice, runner: Runner | None) -> dict:
    """:func:`score_choice` on a situation prepared once (:class:`ScoringSituation`)."""
    situation_id, frame, key = s.situation_id, s.frame, s.key
    if s.reason is not None:
        return _result_row(situation_id, excluded=True, note=s.reason, situation_key=key)
    ok, costs, min_cost, worst = s.ok, s.costs, s.min_cost, s.worst

    if choice.probabilities is not None:
        return _expected_row(situation_id, frame, choice, ok, costs, min_cost, worst, key)
    if choice.row is not None:
        r = int(choice.row)
        if not 0 <= r < len(frame):
            raise IndexError(f"{situation_id}: choice row {r} is outside the {len(frame)} rows offered")
        cells = s.cells
        yaw_index = int(cells["yaw_index"][r])
        cost = float(cells["cost"][r])
        status = str(cells["status"][r])
        collision_free = as_bool(cells["collision_free"][r]) if "collision_free" in cells else False
        wall = float(cells["wall_s"][r]) if "wall_s" in cells else np.nan
        run_key = str(cells["run_key"][r]) if "run_key" in cells else ""
    elif choice.init_trajectory is not None:
        if runner is None:
            raise ValueError(f"{situation_id}: the method returned an initial trajectory, but no "
                             "runner was given to optimise from it")
        out = runner(situation_id, np.asarray(choice.init_trajectory, dtype=float))
        yaw_index = TRAJECTORY_INIT
        cost = float(out.get("cost", np.nan))
        status = str(out.get("status", "error"))
        collision_free = as_bool(out.get("collision_free", False))
        wall = float(out.get("wall_s", np.nan))
        run_key = str(out.get("run_key", ""))
    else:
        raise ValueError(f"{situation_id}: a Choice needs either row, init_trajectory or probabilities")

    failed = status in FAILED_STATUSES or not np.isfinite(cost)
    colliding = not failed and "collision_free" in frame.columns and not collision_free
    note = choice.note
    if failed or colliding:
        # A failed or colliding run is the worst outcome a method can pick: score it as the worst
        # collision-free goal (issue 14 item 2).
        why = f"chosen run failed ({status})" if failed else "chosen run collides"
        note = "; ".join(x for x in (note, f"{why}: scored as the worst collision-free goal") if x)
        loss = loss_over_min_pct(worst, min_cost)
        collision_free = False  # a failed run is not a usable result, whatever its last waypoints did
        failed = True
    else:
        loss = loss_over_min_pct(cost, min_cost)
    return _result_row(
        situation_id, chosen_yaw_index=yaw_index, chosen_cost=cost, min_cost=min_cost,
        loss_over_min_pct=loss, best=bool(not failed and cost <= min_cost), collision_free=collision_free,
        status=status, failed=failed, run_wall_s=wall, run_key=run_key, note=note, situation_key=key,
    )


def _situation_key(frame: pd.DataFrame) -> str:
    """The situation's content key (``Situation.key()``) when the table carries it, else ``""``."""
    if "situation_key" not in frame.columns or not len(frame):
        return ""
    return str(frame["situation_key"].iloc[0])


def _expected_row(situation_id: str, frame: pd.DataFrame, choice: Choice, ok: np.ndarray, costs: np.ndarray,
                  min_cost: float, worst: float, key: str) -> dict:
    """Score a distribution over the rows by its exact expectation (each unusable row: the worst goal)."""
    p = np.asarray(choice.probabilities, dtype=float).reshape(-1)
    if p.shape != (len(frame),) or not np.isfinite(p).all() or (p < 0).any() or not np.isclose(p.sum(), 1.0):
        raise ValueError(f"{situation_id}: Choice.probabilities must be {len(frame)} non-negative numbers "
                         f"summing to 1, got {p!r}")
    scored = np.where(ok, costs, worst)
    expected_cost = float(p @ scored)
    free = frame["collision_free"].map(as_bool).to_numpy(dtype=float) if "collision_free" in frame else ok
    return _result_row(
        situation_id, chosen_yaw_index=EXPECTATION, chosen_cost=expected_cost, min_cost=min_cost,
        loss_over_min_pct=loss_over_min_pct(expected_cost, min_cost),
        # the flags become probabilities: of choosing a best goal, of choosing a collision-free run
        best=float(p @ (ok & (costs <= min_cost))), collision_free=float(p @ np.where(ok, free, 0.0)),
        status="expectation", failed=False, note=choice.note, situation_key=key,
        run_wall_s=float(p @ frame["wall_s"].to_numpy(dtype=float)) if "wall_s" in frame else np.nan,
    )


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------
@dataclass
class MethodResult:
    """One method (and variant) evaluated on one experiment.

    ``choices`` has one row per test situation (:data:`CHOICE_COLUMNS`); ``validation_curve`` one
    entry per grid combination, ``{"params", "loss_over_min_pct", "n_situations"}`` (Fig. 6 right);
    ``predictions`` (learners with ``predicts_cost``) the test rows' actual and predicted cost
    (Fig. 6 left and centre).
    """

    method: str
    variant: str | None
    hyperparameters: dict[str, Any]
    validation_curve: list[dict[str, Any]]
    choices: pd.DataFrame
    fit_s: float
    predictions: pd.DataFrame | None = None
    error: str | None = None  # the traceback when the method itself failed (no choices then)
    # the method read the test outcomes to choose (the oracle, ``Learner.needs_outcomes``): a bound
    # on what a method can reach, shown on the leaderboard but never ranked or used as the reference
    sees_test_outcomes: bool = False

    @property
    def label(self) -> str:
        return self.method if self.variant is None else f"{self.method} ({self.variant})"


@dataclass
class ExperimentResult:
    """Every method of one suite experiment; ``goal_count_curve`` has :data:`GOAL_COUNT_COLUMNS`.

    ``excluded_no_collision_free`` counts the test situations without a usable (collision-free,
    non-failed) run. With replications (issue 15 item 2) the result is the pooled one (every
    method's choices concatenated, a ``replication`` column telling them apart) and
    ``replications`` holds each replication's own result, in order.
    """

    name: str
    similarity: float | None
    methods: list[MethodResult]
    goal_count_curve: pd.DataFrame | None = None
    notes: list[str] = field(default_factory=list)
    excluded_no_collision_free: int = 0
    replications: list[ExperimentResult] = field(default_factory=list)


@dataclass(frozen=True)
class MethodRun:
    """What to evaluate: a registered factory's name, its variant, fixed params and search grid."""

    method: str
    variant: str | None = None
    params: Mapping[str, Any] = field(default_factory=dict)
    grid: Mapping[str, Sequence[Any]] = field(default_factory=dict)


def as_method_run(spec: Any) -> MethodRun:
    """Accept a :class:`MethodRun`, a mapping, a ``(method, variant, params, grid)`` tuple or any
    object with those attributes."""
    if isinstance(spec, MethodRun):
        return spec
    if isinstance(spec, Mapping):
        return MethodRun(spec["method"], spec.get("variant"), dict(spec.get("params") or {}),
                         dict(spec.get("grid") or {}))
    if isinstance(spec, tuple):
        method, variant, params, grid = spec
        return MethodRun(method, variant, dict(params or {}), dict(grid or {}))
    return MethodRun(spec.method, getattr(spec, "variant", None), dict(getattr(spec, "params", None) or {}),
                     dict(getattr(spec, "grid", None) or {}))


# --------------------------------------------------------------------------------------------
# Protocol
# --------------------------------------------------------------------------------------------
def _situations(table: GoalTable) -> Iterator[tuple[str, pd.DataFrame]]:
    for sid, sub in table.frame.groupby("situation_id", sort=False):
        yield str(sid), sub.reset_index(drop=True)


def _offered(learner: Any, table: GoalTable, frame: pd.DataFrame) -> GoalTable:
    """The rows a learner may look at when choosing: outcomes hidden unless it is the oracle."""
    sub = GoalTable(frame, table.feature_columns, table.trajectory, table.extras)
    return sub if needs_outcomes(learner) else sub.without_outcomes()


def choose_all(learner: Any, table: GoalTable, runner: Runner | None, seed: int) -> pd.DataFrame:
    """Let a fitted learner choose in every situation of ``table`` and score each choice."""
    rows = []
    for sid, frame in _situations(table):
        reason = exclusion_reason(frame)
        if reason is not None:  # kept and counted, never silently dropped
            rows.append(_result_row(sid, excluded=True, note=reason, situation_key=_situation_key(frame)))
            continue
        offered = _offered(learner, table, frame)
        rng = situation_rng(seed, sid)
        t0 = time.perf_counter()
        choice = learner.choose(offered, rng)
        choose_ms = 1e3 * (time.perf_counter() - t0)
        if not isinstance(choice, Choice):
            raise TypeError(f"{type(learner).__name__}.choose returned {type(choice).__name__}, "
                            "expected harness.api.Choice")
        row = score_choice(sid, frame, choice, runner)
        row["choose_ms"] = choose_ms
        rows.append(row)
    return pd.DataFrame(rows, columns=list(CHOICE_COLUMNS))


def mean_loss(choices: pd.DataFrame) -> float:
    """Mean loss over min of the scored (non-excluded) situations; NaN when there are none."""
    scored = choices.loc[~choices["excluded"].astype(bool), "loss_over_min_pct"].to_numpy(dtype=float)
    return float(scored.mean()) if scored.size else float("nan")


def _grid_combinations(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    names = list(grid)
    axes = []
    for name in names:
        values = grid[name]
        if not isinstance(values, (str, bytes, Mapping)) and hasattr(values, "__iter__"):
            values = list(values)
        if not isinstance(values, list) or not values:
            raise ValueError(f"hyper-parameter grid entry {name!r} must be a non-empty list of values")
        axes.append(values)
    return [dict(zip(names, combo)) for combo in itertools.product(*axes)]


def _build(factory: Factory, variant: str | None, params: Mapping[str, Any], combo: Mapping[str, Any]):
    clash = set(params) & set(combo)
    if clash:
        raise ValueError(f"parameters {sorted(clash)} are both fixed in the suite and searched on validation")
    return factory(variant=variant, **params, **combo)


def _fit(learner: Any, train: GoalTable, what: str):
    try:
        return learner.fit(train) or learner
    except Exception as exc:
        exc.add_note(f"while fitting {what}")
        raise


def _predictions(learner: Any, test: _TestRows) -> pd.DataFrame | None:
    """The test rows' actual and predicted final cost (``MethodResult.predictions``), one
    :func:`~harness.api.predict_cost` call per situation on its rows without outcomes."""
    if not predicts_cost(learner):
        return None
    parts = [(s.situation_ids, s.yaw_index, s.cost, predict_cost(learner, s.offered)) for s in test.situations()]
    if not parts:
        return None
    sids, yaws, costs, predicted = (np.concatenate(column) for column in zip(*parts))
    return pd.DataFrame({"situation_id": sids, "yaw_index": yaws, "cost": costs, "predicted_cost": predicted})


@dataclass(frozen=True)
class _TestSituation:
    offered: GoalTable        # the situation's rows without outcomes, indexed from 0
    situation_ids: np.ndarray
    yaw_index: np.ndarray
    cost: np.ndarray


@dataclass
class _TestRows:
    """The test split of an experiment, cut into situations once for every final fit's cost
    predictions (:func:`_predictions`) instead of once per fit: grouping, re-indexing and hiding
    the outcomes of fig9_main's 108 test situations cost ~65 ms, more than many a learner's
    predictions. A process that unpickles it cuts its own copy once (``situations`` travels
    uncut)."""

    table: GoalTable
    _situations: list[_TestSituation] | None = field(default=None, repr=False, compare=False)

    def situations(self) -> list[_TestSituation]:
        if self._situations is None:
            table = self.table
            self._situations = [
                _TestSituation(GoalTable(frame, table.feature_columns, None, table.extras).without_outcomes(),
                               frame["situation_id"].to_numpy(), frame["yaw_index"].to_numpy(),
                               frame["cost"].to_numpy(dtype=float))
                for _, frame in _situations(table)
            ]
        return self._situations

    def __getstate__(self) -> dict:
        return {"table": self.table, "_situations": None}


@dataclass
class _OfferedRows(GoalTable):
    """A situation's rows offered to every grid combination: the feature matrix is extracted from
    the frame once (``X`` hands out a fresh copy each time, as :class:`GoalTable` does)."""

    _features: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def X(self) -> np.ndarray:
        if self._features is None:
            self._features = GoalTable.X.fget(self)
        return self._features.copy()


def _prepare_validation(table: GoalTable) -> list[ScoringSituation]:
    """The scored situations of a validation split, prepared once for every grid combination (and
    method) scored on them; excluded ones count in no mean and are left out."""
    prepared = (ScoringSituation.of(sid, frame) for sid, frame in _situations(table))
    return [s for s in prepared if s.reason is None]


@dataclass
class _LowCostRows:
    """The low- and medium-cost validation examples (paper Fig. 6 right), pooled into one table:
    the usable rows whose cost is at most the :data:`LOW_MEDIUM_QUANTILE` quantile of every usable
    validation cost. Prepared once per search; a cost prediction is per row, so one call scores all."""

    rows: GoalTable | None
    cost: np.ndarray

    @classmethod
    def of(cls, situations: list[ScoringSituation], table: GoalTable) -> _LowCostRows:
        """From the prepared validation situations of ``table`` (its feature columns and extras)."""
        pooled = np.concatenate([s.costs[s.ok] for s in situations]) if situations else np.array([])
        if not pooled.size:
            return cls(None, pooled)
        cut = float(np.quantile(pooled, LOW_MEDIUM_QUANTILE))
        keep = [s.ok & (s.costs <= cut) for s in situations]
        # one boolean selection of all the situations' rows: the rows, order and dtypes of
        # concatenating each situation's kept rows, without ~90 selections of wide frames (~2 ms
        # each, before the fits can start)
        used = [(s, k) for s, k in zip(situations, keep, strict=True) if k.any()]
        frame = pd.concat([s.frame for s, _ in used], ignore_index=True)[np.concatenate([k for _, k in used])]
        rows = GoalTable(frame.reset_index(drop=True), table.feature_columns, None, table.extras)
        return cls(rows.without_outcomes(), np.concatenate([s.costs[k] for s, k in used]))


def _low_cost_fit_error(learner: Any, rows: _LowCostRows) -> tuple[float, int]:
    """RMSE of the learner's predicted cost (:func:`harness.api.predict_cost`) on the low- and
    medium-cost validation examples, and their number."""
    if rows.rows is None:
        return float("nan"), 0
    e = predict_cost(learner, rows.rows) - rows.cost
    return float(np.sqrt(np.mean(e ** 2))), int(e.size)


def _evenly_spaced(n_rows: int, n_goals: int) -> np.ndarray:
    """``n_goals`` positions spread evenly over ``n_rows`` (a coarser discretisation of the yaw)."""
    if n_goals >= n_rows:
        return np.arange(n_rows)
    return np.unique(np.round(np.linspace(0, n_rows - 1, n_goals)).astype(int))


def goal_count_curve(learner: Any, method: str, variant: str | None, test: GoalTable,
                     goal_counts: Sequence[int], seed: int) -> pd.DataFrame | None:
    """Fig. 9 right: offer each test situation only ``n`` goals (evenly spaced in yaw) and record
    the cost of the goal the learner picks among them against the best cost among them.

    Returns one row per ``n`` with the means over the situations; ``None`` for a method that
    chooses trajectories rather than goals.
    """
    out = []
    for n in sorted(set(int(g) for g in goal_counts)):
        if n < 1:
            raise ValueError(f"goal count {n} must be at least 1")
        picked, true = [], []
        for sid, frame in _situations(test):
            frame = frame.sort_values("yaw_index", kind="stable").reset_index(drop=True)
            sub = frame.iloc[_evenly_spaced(len(frame), n)].reset_index(drop=True)
            ok = usable_runs(sub)
            if not ok.any():
                continue
            choice = learner.choose(_offered(learner, test, sub), situation_rng(seed, sid, n))
            if choice.row is None:
                return None
            costs = sub["cost"].to_numpy(dtype=float)
            r = int(choice.row)
            picked.append(costs[r] if ok[r] else costs[ok].max())
            true.append(costs[ok].min())
        if picked:
            out.append({"method": method, "variant": variant, "n_goals": n,
                        "predicted_min_cost": float(np.mean(picked)), "true_min_cost": float(np.mean(true)),
                        "n_situations": len(picked)})
    return pd.DataFrame(out, columns=list(GOAL_COUNT_COLUMNS)) if out else None


def __getattr__(name: str) -> Any:
    """``evaluate_experiment`` and ``evaluate_method`` live in :mod:`harness.methods_stage` (the
    fits as executor tasks); they are still importable from here, where they always were."""
    if name in ("evaluate_experiment", "evaluate_method"):
        from harness import methods_stage

        return getattr(methods_stage, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def pool_replications(results: Sequence[ExperimentResult]) -> ExperimentResult:
    """One experiment's results over replications as one: every method's choices (and predictions)
    concatenated in replication order, validation curves and hyper-parameters of replication 0,
    the goal-count curve averaged per (method, variant, n_goals), the exclusions summed; the
    per-replication results are kept in ``replications``."""
    first = results[0]
    if len(results) == 1:
        return ExperimentResult(first.name, first.similarity, first.methods, first.goal_count_curve,
                                list(first.notes), first.excluded_no_collision_free, [first])
    methods = []
    for i, m in enumerate(first.methods):
        same = [r.methods[i] for r in results]
        if any((x.method, x.variant) != (m.method, m.variant) for x in same):
            raise ValueError(f"experiment {first.name}: replications list different methods")
        predictions = [x.predictions for x in same if x.predictions is not None]
        methods.append(MethodResult(
            method=m.method, variant=m.variant, hyperparameters=m.hyperparameters,
            validation_curve=m.validation_curve,
            choices=pd.concat([x.choices for x in same], ignore_index=True),
            fit_s=float(np.mean([x.fit_s for x in same])),
            predictions=pd.concat(predictions, ignore_index=True) if predictions else None,
            error="; ".join(f"replication {k}: {x.error}" for k, x in enumerate(same) if x.error) or None,
            sees_test_outcomes=any(x.sees_test_outcomes for x in same),
        ))
    curves = [r.goal_count_curve for r in results if r.goal_count_curve is not None]
    curve = None
    if curves:
        keys = ["method", "variant", "n_goals"]
        c = pd.concat(curves, ignore_index=True)
        c["variant"] = c["variant"].astype(object).where(c["variant"].notna(), "")
        curve = c.groupby(keys, sort=False, as_index=False).agg(
            predicted_min_cost=("predicted_min_cost", "mean"), true_min_cost=("true_min_cost", "mean"),
            n_situations=("n_situations", "sum"))
        curve["variant"] = curve["variant"].replace("", None)
        curve = curve[list(GOAL_COUNT_COLUMNS)]
    notes = [f"replication {k}: {n}" for k, r in enumerate(results) for n in r.notes]
    return ExperimentResult(first.name, first.similarity, methods, curve, notes,
                            sum(r.excluded_no_collision_free for r in results), list(results))


# --------------------------------------------------------------------------------------------
# Summary statistics
# --------------------------------------------------------------------------------------------
def bootstrap_ci(values: np.ndarray, n_boot: int, seed: int, level: float = 0.95) -> list[float] | None:
    """Seeded percentile bootstrap interval of the mean; ``None`` without resamples or data."""
    values = np.asarray(values, dtype=float)
    if n_boot <= 0 or values.size == 0:
        return None
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), values.size]))
    chunk = max(1, 2_000_000 // values.size)  # bounded memory for large n_boot × n
    means = np.empty(n_boot)
    for start in range(0, n_boot, chunk):
        stop = min(n_boot, start + chunk)
        idx = rng.integers(0, values.size, size=(stop - start, values.size))
        means[start:stop] = values[idx].mean(axis=1)
    tail = 100.0 * (1.0 - level) / 2.0
    lo, hi = np.percentile(means, [tail, 100.0 - tail])
    return [float(lo), float(hi)]


def _rate(column: pd.Series) -> np.ndarray:
    """A flag column as numbers: bools (and their CSV strings) as 0/1, an expectation's probability as is."""
    return np.array([v if isinstance(v, (float, np.floating)) and not isinstance(v, bool) and np.isfinite(v)
                     else float(as_bool(v)) for v in column], dtype=float)


def summarize(choices: pd.DataFrame, n_boot: int, seed: int) -> dict[str, Any]:
    """The leaderboard metrics of one method: loss over min (mean — the paper's number — median,
    seeded bootstrap 95 % interval), best-goal rate, collision-free rate, counts of scored
    situations, failed choices (scored as the worst goal) and excluded situations."""
    excluded = choices["excluded"].astype(bool).to_numpy()
    scored = choices.loc[~excluded]
    loss = scored["loss_over_min_pct"].to_numpy(dtype=float)
    if not np.isfinite(loss).all():
        raise ValueError("a scored situation has no finite loss over min; it should have been excluded")
    n = int(loss.size)
    choose_ms = scored["choose_ms"].to_numpy(dtype=float) if "choose_ms" in scored else np.array([])
    choose_ms = choose_ms[np.isfinite(choose_ms)]
    return {
        "loss_over_min_pct": {
            "mean": float(loss.mean()) if n else None,
            "median": float(np.median(loss)) if n else None,
            "ci95": bootstrap_ci(loss, n_boot, seed),
        },
        "best_goal_rate": float(_rate(scored["best"]).mean()) if n else None,
        "collision_free_rate": float(_rate(scored["collision_free"]).mean()) if n else None,
        "n_test_situations": n,
        "failed_choices": int(scored["failed"].astype(bool).sum()),
        "excluded_situations": int(excluded.sum()),
        "choose_ms": float(choose_ms.mean()) if choose_ms.size else None,
    }
