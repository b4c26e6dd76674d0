"""The methods stage: every learner fit of an experiment as a task for the run's executor
(issue 19 item 3; docs/design.md §7; the protocol is §5 and :mod:`harness.evaluation`).

A method with a hyper-parameter grid and a validation split costs one fit per grid combination
plus the refit of the winner; those fits are independent, so they are the unit of work:

* **wave 1** — one :class:`FitTask` per (method, grid combination), fitted on train and asked for
  its choices on the prepared validation situations (and, for ``low_cost_fit_error`` learners, its
  fit error on the low- and medium-cost rows); plus the final task of every method without a search;
* **wave 2** — the final task of every searched method, with the combination its validation
  criterion chose: fitted on train, asked for its choices on test, its cost predictions and its
  goal-count curve. Wave 2 streams behind wave 1 (a :class:`~harness.executors.Feed`): a method's
  refit is put ahead of the waiting grid points as soon as its own grid is back, not after every
  method's grid. A search whose validation choices are trajectories is scored (by optimizer runs
  through the same executor, which cannot be re-entered) and refitted once the stream is over.

A task runs :func:`run_fit_task` wherever the executor puts it and returns only what the learner
decided (its :class:`~harness.api.Choice` per situation, timings, predictions); *scoring* stays in
the driver with the functions of :mod:`harness.evaluation`, and so does the optimizer run from a
trajectory a method hands back (the nearest-neighbour baseline's runner needs the driver's store).
Results are assembled by (method, combination) position, so they do not depend on the order tasks
finish in, the executor or its worker count; a learner's randomness comes from its own
``random_state`` and :func:`~harness.evaluation.situation_rng`, never from the process.

Without an executor (``executor=None``, the tests, a remote cluster that cannot read the store)
the same tasks run in this process, through the same :func:`run_fit_task`.
"""

from __future__ import annotations

import logging
import os
import pickle
import tempfile
import threading
import time
import traceback
import uuid
from contextlib import contextmanager
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from harness.api import (
    Choice,
    GoalTable,
    learner_declares_fit_signature,
    learner_fit_signature,
    learner_validation_criterion,
    needs_outcomes,
)
from harness.evaluation import (
    CHOICE_COLUMNS,
    CRITERIA,
    ExperimentResult,
    Factory,
    MethodResult,
    MethodRun,
    Runner,
    ScoringSituation,
    _build,
    _fit,
    _grid_combinations,
    _low_cost_fit_error,
    _LowCostRows,
    _OfferedRows,
    _predictions,
    _prepare_validation,
    _result_row,
    _situations,
    _TestRows,
    as_method_run,
    goal_count_curve,
    loss_over_min_pct,
    runs_ahead,
    runs_optimizer,
    score_choice,
    score_prepared,
    situation_rng,
)
from harness.executors import Feed, RunFailure
from harness.progress import advance

log = logging.getLogger("harness.methods_stage")


# --------------------------------------------------------------------------------------------
# The task and what it hands back
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Offered:
    """The situations a fitted learner chooses in, packed as one frame and each situation's row
    bounds: a task travels to a worker as a handful of arrays (pickling ~90 small DataFrames
    instead cost ~0.1 s to send and ~0.2 s to receive, per task).

    :meth:`situations` gives ``(situation_id, hidden, shown)``: the rows without and with the
    outcome columns (the oracle, ``needs_outcomes``, gets the latter), each situation's frame indexed
    from 0. Cutting them out costs ~0.2 s (pandas), as much as many a fit, so each process does it
    once per ``token`` (every task of an experiment carries the same validation and test situations)
    and the grid's fits share them, as they shared the prepared validation situations before the
    stage was parallel.
    """

    frame: pd.DataFrame
    situation_ids: tuple[str, ...]
    bounds: tuple[int, ...]              # rows bounds[k]:bounds[k+1] are situation k
    feature_columns: tuple[str, ...]
    trajectory: Any = None
    extras: Mapping[str, Any] = field(default_factory=dict)
    token: str = ""                      # names this content for the per-process cache

    @classmethod
    def of(cls, frames: Sequence[tuple[str, pd.DataFrame]], table: GoalTable) -> Offered:
        bounds = np.cumsum([0] + [len(f) for _, f in frames]).tolist()
        frame = pd.concat([f for _, f in frames], ignore_index=True) if frames else table.frame.iloc[:0]
        return cls(frame, tuple(sid for sid, _ in frames), tuple(bounds), tuple(table.feature_columns),
                   table.trajectory, table.extras, uuid.uuid4().hex)

    def __len__(self) -> int:
        return len(self.situation_ids)

    def situations(self) -> list[tuple[str, GoalTable, GoalTable]]:
        return _CUT.get(self.token, self._cut) if self.token else self._cut()

    def _cut(self) -> list[tuple[str, GoalTable, GoalTable]]:
        out = []
        for k, sid in enumerate(self.situation_ids):
            rows = self.frame.iloc[self.bounds[k]:self.bounds[k + 1]].reset_index(drop=True)
            shown = _OfferedRows(rows, self.feature_columns, self.trajectory, dict(self.extras))
            hidden = shown.without_outcomes()
            out.append((sid, _OfferedRows(hidden.frame, hidden.feature_columns, None, hidden.extras), shown))
        return out


class _Kept:
    """What this process built or loaded for a token, the oldest dropped first beyond ``size``
    entries: the cache behind :meth:`Offered.situations` and :meth:`Parcel.get`. Tokens are fresh
    per experiment, so an entry is never stale, only no longer asked for."""

    def __init__(self, size: int):
        self.size = size
        self._items: dict[str, Any] = {}

    def get(self, token: str, make: Callable[[], Any]) -> Any:
        hit = self._items.get(token)
        if hit is None:
            hit = make()
            while len(self._items) >= self.size:
                self._items.pop(next(iter(self._items)))
            self._items[token] = hit
        return hit


_CUT = _Kept(4)       # Offered.token -> its situations cut out: an experiment's validation and test, the next one's
_PARCELS = _Kept(10)  # Parcel.token -> its value: one experiment's five parcels, and the next one's


class Parcel:
    """A large read-only value every task of an experiment carries (its train table, its offered
    validation and test situations), sent to each worker process once instead of with every task.

    Pickling a parcel writes its value to one file in ``directory`` (the first time only; written
    to a temporary name and renamed, so a reader never sees half a file) and sends the path; a
    process that unpickles it loads the file once and keeps the value under the parcel's token.
    Without that, each of fig9_main's ~130 tasks per replication pickled ~1.5 MB of pandas frames,
    which cost the driver ~18 ms to send and each worker as much to rebuild, per task.

    Only for executors whose workers read the driver's files (``Executor.reads_driver_files``); in
    this process :meth:`get` returns the value itself.
    """

    def __init__(self, value: Any, directory: str):
        self.token = uuid.uuid4().hex
        self.path = os.path.join(directory, f"{self.token}.pkl")
        self._value = value
        self._written = False
        self._lock = threading.Lock()  # an executor may pickle tasks from more than one thread

    def get(self) -> Any:
        if self._value is not None:
            return self._value
        return _PARCELS.get(self.token, self._load)

    def _load(self) -> Any:
        with open(self.path, "rb") as fh:
            return pickle.load(fh)

    def __getstate__(self) -> dict:
        with self._lock:
            if not self._written:
                tmp = f"{self.path}.tmp"
                with open(tmp, "wb") as fh:
                    pickle.dump(self._value, fh, protocol=pickle.HIGHEST_PROTOCOL)
                os.replace(tmp, self.path)
                self._written = True
        return {"token": self.token, "path": self.path}

    def __setstate__(self, state: dict) -> None:
        self.token, self.path, self._value, self._written = state["token"], state["path"], None, True
        self._lock = threading.Lock()


def _unwrap(value: Any) -> Any:
    return value.get() if isinstance(value, Parcel) else value


@contextmanager
def _parcels(executor: Any):
    """``wrap(value)``: a :class:`Parcel` of ``value`` when the fits travel to workers, else
    ``value``; the parcels' files are removed when the experiment's fits are done."""
    if executor is None:
        yield lambda value: value
        return
    with tempfile.TemporaryDirectory(prefix="harness-fits-") as directory:
        yield lambda value: None if value is None else Parcel(value, directory)


@dataclass(frozen=True)
class FitTask:
    """One learner fit and what the fitted learner is asked (picklable: the factory by reference)."""

    method_index: int              # position of the method in the experiment
    combo_index: int | None        # position in the grid; None: the final fit
    factory: Factory
    method: str
    variant: str | None
    params: Mapping[str, Any]
    combo: Mapping[str, Any]
    train: GoalTable | Parcel
    offered: Offered | Parcel      # validation (wave 1) or test (final) situations, in scoring order
    seed: int
    low_cost: _LowCostRows | Parcel | None = None     # validation of a ``low_cost_fit_error`` learner
    test: _TestRows | Parcel | None = None            # final: cost predictions and the goal-count curve
    goal_counts: tuple[int, ...] = ()

    @property
    def label(self) -> str:
        return self.method if self.variant is None else f"{self.method} ({self.variant})"


@dataclass
class FitOutcome:
    """What a task's fitted learner decided; ``error`` (``"Type: message"``) when it raised."""

    choices: list[Choice] = field(default_factory=list)
    choose_ms: list[float] = field(default_factory=list)
    fit_s: float = 0.0
    fit_error: tuple[float, int] | None = None          # RMSE on the low-/medium-cost rows, their number
    predictions: pd.DataFrame | None = None
    goal_count_curve: pd.DataFrame | None = None
    chooses_trajectories: bool = False                  # left out of the goal-count curve
    sees_test_outcomes: bool = False
    error: str | None = None
    trace: str = ""
    exception: BaseException | None = None  # the exception itself, when it pickles (evaluate_method re-raises it)


def run_fit_task(task: FitTask) -> FitOutcome:
    """Fit the task's learner on train and record its choices (module-level: runs in any worker).

    Never raises for a learner's failure: the exception comes back as ``FitOutcome.error`` with
    its traceback, so one broken method costs only its own rows.
    """
    what = task.label if task.combo_index is None else f"{task.label} with {dict(task.combo)}"
    try:
        train, offered, low_cost, test = (_unwrap(v) for v in (task.train, task.offered, task.low_cost, task.test))
        t0 = time.perf_counter()
        learner = _fit(_build(task.factory, task.variant, task.params, task.combo), train, what)
        out = FitOutcome(fit_s=time.perf_counter() - t0, sees_test_outcomes=bool(needs_outcomes(learner)))
        sees = out.sees_test_outcomes
        for situation_id, hidden, shown in offered.situations():
            rng = situation_rng(task.seed, situation_id)
            t1 = time.perf_counter()
            choice = learner.choose(shown if sees else hidden, rng)
            out.choose_ms.append(1e3 * (time.perf_counter() - t1))
            if not isinstance(choice, Choice):
                raise TypeError(f"{type(learner).__name__}.choose returned {type(choice).__name__}, "
                                "expected harness.api.Choice")
            out.choices.append(choice)
        if low_cost is not None:
            out.fit_error = _low_cost_fit_error(learner, low_cost)
        if test is not None:
            out.predictions = _predictions(learner, test)
            if task.goal_counts:
                out.goal_count_curve = goal_count_curve(learner, task.method, task.variant, test.table,
                                                        task.goal_counts, task.seed)
                out.chooses_trajectories = out.goal_count_curve is None
        return out
    except Exception as exc:  # noqa: BLE001 - reported as the method's error, never a crash of the stage
        return FitOutcome(error=f"{type(exc).__name__}: {exc}", trace=traceback.format_exc(),
                          exception=exc if _pickles(exc) else None)


def _pickles(obj: Any) -> bool:
    import pickle

    try:
        pickle.dumps(obj)
    except Exception:  # noqa: BLE001 - any reason it cannot travel
        return False
    return True


# --------------------------------------------------------------------------------------------
# In the driver: plan, run, score, assemble
# --------------------------------------------------------------------------------------------
@dataclass
class _Method:
    """One method of the experiment while its tasks are out."""

    index: int
    factory: Factory
    run: MethodRun
    criterion: str = "loss_over_min"
    combos: list[dict[str, Any]] = field(default_factory=list)   # searched on validation (may be empty)
    curve: list[dict[str, Any]] = field(default_factory=list)
    best_combo: dict[str, Any] = field(default_factory=dict)
    final: FitOutcome | None = None
    result: MethodResult | None = None  # scored while the stream runs, when no optimizer run is needed
    error: str | None = None
    trace: str = ""
    exception: BaseException | None = None

    @property
    def label(self) -> str:
        return self.run.method if self.run.variant is None else f"{self.run.method} ({self.run.variant})"


def _test_offered(scoring: Sequence[ScoringSituation], test: GoalTable) -> Offered:
    """The test situations a learner chooses in (the excluded ones are scored without asking)."""
    return Offered.of([(s.situation_id, s.frame) for s in scoring if s.reason is None], test)


def _validation_loss(choices: Sequence[Choice], situations: Sequence[ScoringSituation],
                     runner: Runner | None) -> tuple[float, int]:
    """Mean loss over min of one combination's validation choices, and their number: a chosen row
    scored from the prepared arrays exactly as :func:`~harness.evaluation.score_choice` would, any
    other choice (a trajectory, a distribution) through ``score_choice`` itself."""
    losses = []
    runner = runs_ahead(runner, [(s.situation_id, c) for s, c in zip(situations, choices, strict=True)])
    for s, choice in zip(situations, choices, strict=True):
        if choice.row is None:
            losses.append(score_choice(s.situation_id, s.frame, choice, runner)["loss_over_min_pct"])
            continue
        r = int(choice.row)
        if not 0 <= r < len(s.costs):
            raise IndexError(f"{s.situation_id}: choice row {r} is outside the {len(s.costs)} rows offered")
        failed = not s.ok[r]
        losses.append(loss_over_min_pct(s.worst if failed else float(s.costs[r]), s.min_cost))
    return (float(np.asarray(losses, dtype=float).mean()) if losses else float("nan")), len(losses)


def _test_choices(outcome: FitOutcome, scoring: Sequence[ScoringSituation], runner: Runner | None) -> pd.DataFrame:
    """The choices table of a final fit: every test situation, in order, scored (as
    :func:`~harness.evaluation.choose_all` does); ``scoring`` is prepared once per experiment."""
    offered = [s for s in scoring if s.reason is None]
    runner = runs_ahead(runner, [(s.situation_id, c) for s, c in zip(offered, outcome.choices, strict=True)])
    rows, k = [], 0
    for s in scoring:
        if s.reason is not None:  # kept and counted, never silently dropped
            rows.append(_result_row(s.situation_id, excluded=True, note=s.reason, situation_key=s.key))
            continue
        row = score_prepared(s, outcome.choices[k], runner)
        row["choose_ms"] = outcome.choose_ms[k]
        rows.append(row)
        k += 1
    return pd.DataFrame(rows, columns=list(CHOICE_COLUMNS))


def _stream(feed: Feed, executor: Any, weight: Callable[[FitTask], int]) -> Iterator[tuple[FitTask, FitOutcome]]:
    """Run the tasks of ``feed`` (through ``executor``, else here) and hand each back with its
    outcome as it finishes; the consumer may put more tasks into ``feed`` between two outcomes.
    Each outcome ticks the stage's progress by ``weight(task)`` (the grid points it answers)."""
    def tick(task: FitTask) -> None:
        advance(weight(task), task.label if task.combo_index is None else f"{task.label}: validation search")

    if executor is None:
        for task in feed:
            outcome = run_fit_task(task)
            tick(task)
            yield task, outcome
        return
    for task, result in executor.run(run_fit_task, feed):
        if isinstance(result, RunFailure):  # the worker died or the task could not travel
            last = result.message.strip().splitlines()[-1:] or [""]
            result = FitOutcome(error=f"{result.status}: {last[0]}", trace=result.message)
        tick(task)
        yield task, result


def _share_fits(wave: list[FitTask]) -> tuple[list[FitTask], dict[int, list[FitTask]]]:
    """The grid points of ``wave`` whose learners declare the same fit (:func:`~harness.api.
    learner_fit_signature`, e.g. a cost regressor's data-efficient variant at ``truncate_quantile
    = 1`` and its vanilla variant at the same other parameters) fitted once.

    Returns the tasks to run and, by ``id`` of a task among them, the tasks it also answers: the
    same fit on the same training table, the same validation situations and seed give those
    methods the very choices their own fit would (and the fit error, where one asks for it, from
    the task that computes it: a task that needs the low-cost rows runs, the others ride along).
    Final fits and tasks whose learner cannot be built are never shared.
    """
    groups: dict[Any, list[int]] = {}
    for i, task in enumerate(wave):
        if task.combo_index is None or not learner_declares_fit_signature(task.factory):
            continue
        try:
            signature = learner_fit_signature(_build(task.factory, task.variant, task.params, task.combo))
            hash(signature)
        except Exception:  # noqa: BLE001 - the task itself reports a learner that cannot be built
            continue
        if signature is not None:
            # the same training table and validation situations: the very objects (parcels) here
            groups.setdefault((signature, id(task.train), id(task.offered), task.seed), []).append(i)
    riders: dict[int, list[int]] = {}
    for members in groups.values():
        if len(members) > 1:
            lead = next((i for i in members if wave[i].low_cost is not None), members[0])
            riders[lead] = [i for i in members if i != lead]
    skipped = {i for r in riders.values() for i in r}
    return ([task for i, task in enumerate(wave) if i not in skipped],
            {id(wave[lead]): [wave[i] for i in r] for lead, r in riders.items()})


def _method_result(m: _Method, scoring: Sequence[ScoringSituation], runner: Runner | None) -> MethodResult:
    if m.error is None:
        try:
            choices = _test_choices(m.final, scoring, runner)
        except Exception as exc:  # noqa: BLE001 - e.g. a row outside the offered ones
            _fail(m, f"{type(exc).__name__}: {exc}", traceback.format_exc(), exc)
    if m.error is not None:
        return MethodResult(
            method=m.run.method, variant=m.run.variant, hyperparameters={}, validation_curve=[],  # none was scored
            choices=pd.DataFrame({c: pd.Series(dtype=object) for c in CHOICE_COLUMNS}), fit_s=0.0, error=m.error,
        )
    return MethodResult(
        method=m.run.method, variant=m.run.variant, hyperparameters={**m.run.params, **m.best_combo},
        validation_curve=m.curve, choices=choices, fit_s=m.final.fit_s, predictions=m.final.predictions,
        sees_test_outcomes=m.final.sees_test_outcomes,
    )


def _fail(m: _Method, error: str, trace: str, exception: BaseException | None = None) -> None:
    if m.error is None:  # the first failure of a method is its error
        m.error, m.trace, m.exception = error, trace, exception


def evaluate_experiment(experiment: Any, methods: Sequence[tuple[Factory, Any]], train: GoalTable,
                        validation: GoalTable | None, test: GoalTable, runner: Runner | None, seed: int,
                        goal_counts: Sequence[int] | None = None, replication: int = 0,
                        executor: Any = None) -> ExperimentResult:
    """Evaluate every ``(factory, method spec)`` of one experiment (an ``ExperimentSpec`` or any
    object with ``name`` and ``similarity``; docs/design.md §5).

    Every combination of a method's grid (``itertools.product`` in the grid's order) is built as
    ``factory(variant=variant, **params, **combo)``, fitted on ``train`` and scored on
    ``validation`` by the learner's declared criterion; the lowest wins (ties: the first in grid
    order), is refitted on ``train`` (``fit_s`` times this fit) and chooses once per ``test``
    situation. An empty grid, or no validation split, skips the search. ``goal_counts`` (default:
    the experiment's) adds the Fig. 9 right curve for every method that chooses goals;
    ``replication`` fills the choices' ``replication`` column. ``executor`` runs the fits (see the
    module docstring); ``None`` runs them here. A method that raises is reported without scores,
    its traceback logged; the others keep their rows.
    """
    if goal_counts is None:
        goal_counts = getattr(experiment, "goal_counts", None)
    counts = tuple(int(g) for g in goal_counts or ())
    results, curves, notes = [], [], []
    scoring = _scoring(test)
    for m, result in _evaluate_methods(methods, train, validation, test, scoring, runner, seed, counts, executor):
        if result.error is not None:
            log.error("experiment %s: method %s failed and is reported without scores:\n%s",
                      experiment.name, m.label, m.trace)
            notes.append(f"{m.label}: failed ({result.error}); no scores")
            results.append(result)
            continue
        result.choices["replication"] = int(replication)
        results.append(result)
        if counts:
            if m.final.chooses_trajectories:
                notes.append(f"{result.label}: chooses trajectories, not goals; left out of the goal-count curve")
            elif m.final.goal_count_curve is not None:
                curves.append(m.final.goal_count_curve)
    no_usable = sum(s.reason is not None and not s.ok.any() for s in scoring)
    if no_usable:
        notes.append(f"{no_usable} test situation(s) have no collision-free run: excluded from every method's score")
    return ExperimentResult(
        name=str(experiment.name), similarity=getattr(experiment, "similarity", None), methods=results,
        goal_count_curve=pd.concat(curves, ignore_index=True) if curves else None, notes=notes,
        excluded_no_collision_free=int(no_usable),
    )


def _scoring(test: GoalTable) -> list[ScoringSituation]:
    """Every test situation prepared for scoring, once per experiment (all methods share it)."""
    return [ScoringSituation.of(sid, frame) for sid, frame in _situations(test)]


def _evaluate_methods(methods: Sequence[tuple[Factory, Any]], train: GoalTable, validation: GoalTable | None,
                      test: GoalTable, scoring: Sequence[ScoringSituation], runner: Runner | None, seed: int,
                      counts: tuple[int, ...], executor: Any) -> list[tuple[_Method, MethodResult]]:
    """The two waves of fits (module docstring), then every method's scored result, in order (a
    method whose test choices need no optimizer run was scored as its final fit came back)."""
    plan = [_Method(i, factory, as_method_run(spec)) for i, (factory, spec) in enumerate(methods)]
    prepared = _prepare_validation(validation) if validation is not None and any(m.run.grid for m in plan) else []
    with _parcels(executor) as wrap:  # what every task carries goes to each worker once
        _run_waves(plan, wrap, train, validation, test, prepared, scoring, runner, seed, counts, executor)
    return [(m, m.result if m.result is not None else _method_result(m, scoring, runner)) for m in plan]


def _run_waves(plan: list[_Method], wrap: Any, train: GoalTable, validation: GoalTable | None, test: GoalTable,
               prepared: list[ScoringSituation], scoring: Sequence[ScoringSituation], runner: Runner | None,
               seed: int, counts: tuple[int, ...], executor: Any) -> None:
    """Wave 1 (the grids' fits and the unsearched methods' final fits) and, streaming behind it,
    wave 2 (the searched methods' refits), filling in ``plan``; ``wrap`` packs what every task
    carries."""
    offered_validation = (wrap(Offered.of([(s.situation_id, s.frame) for s in prepared], validation))
                          if prepared else None)
    offered_test = wrap(_test_offered(scoring, test))
    # the test split travels cut into situations once per process, not once per final fit
    train_parcel, test_parcel = wrap(train), wrap(_TestRows(test))
    low_cost = None

    def final_task(m: _Method) -> FitTask:
        return FitTask(m.index, None, m.factory, m.run.method, m.run.variant, m.run.params, m.best_combo,
                       train_parcel, offered_test, seed, test=test_parcel, goal_counts=counts)

    wave1: list[FitTask] = []
    for m in plan:
        try:
            if m.run.grid and validation is not None:
                m.criterion = str(learner_validation_criterion(m.factory, m.run.variant))
                if m.criterion not in CRITERIA:
                    raise ValueError(f"validation criterion {m.criterion!r} is not one of {', '.join(CRITERIA)}")
                m.combos = _grid_combinations(m.run.grid)
                clash = set(m.run.params) & set(m.run.grid)
                if clash:
                    raise ValueError(f"parameters {sorted(clash)} are both fixed in the suite and searched on validation")
                if m.criterion == "low_cost_fit_error" and low_cost is None:
                    low_cost = wrap(_LowCostRows.of(prepared, validation))
                wave1 += [FitTask(m.index, k, m.factory, m.run.method, m.run.variant, m.run.params, combo, train_parcel,
                                  offered_validation, seed,
                                  low_cost=low_cost if m.criterion == "low_cost_fit_error" else None)
                          for k, combo in enumerate(m.combos)]
            else:
                wave1.append(final_task(m))
        except Exception as exc:  # noqa: BLE001 - a broken method must not cost the others their rows
            _fail(m, f"{type(exc).__name__}: {exc}", traceback.format_exc(), exc)

    wave1, riders = _share_fits(wave1)
    # each searched method's grid points back so far (by grid position)
    back: dict[int, dict[int, FitOutcome]] = {m.index: {} for m in plan if m.combos and m.error is None}
    deferred: list[tuple[_Method, list[FitOutcome]]] = []  # validation choices that need optimizer runs
    feed = Feed(wave1)

    def settle_final(m: _Method, outcome: FitOutcome, scored_now: bool = True) -> None:
        if outcome.error is not None:
            _fail(m, outcome.error, outcome.trace, outcome.exception)
        else:
            m.final = outcome
        if scored_now and not _needs_runner(outcome.choices):
            # scored here while the workers fit the methods still out, not after the stream
            m.result = _method_result(m, scoring, runner)

    # wave 2 streams behind wave 1: a searched method's refit is put into the feed as soon as its
    # own grid is back, instead of after every method's grid (a barrier that left workers idle
    # while the slowest grid point finished, and again while the slowest refit did)
    for lead, outcome in _stream(feed, executor, lambda task: 1 + len(riders.get(id(task), ()))):
        if lead.combo_index is None:
            settle_final(plan[lead.method_index], outcome)
            continue
        for task in (lead, *riders.get(id(lead), ())):
            m, grid = plan[task.method_index], back[task.method_index]
            grid[task.combo_index] = outcome
            if len(grid) == len(m.combos):
                outcomes = [grid[k] for k in range(len(m.combos))]
                if any(_needs_runner(o.choices) for o in outcomes if o.error is None):
                    deferred.append((m, outcomes))  # the runner uses the executor, busy with this stream
                elif _search_done(m, outcomes, prepared, runner):
                    # next: a refit ends its method (choices, predictions and curve on test),
                    # and the grid points still in the feed fill the other workers meanwhile
                    feed.put(final_task(m), first=True)
    refits = [m for m, outcomes in deferred if _search_done(m, outcomes, prepared, runner)]
    for task, outcome in _stream(Feed(final_task(m) for m in refits), executor, lambda task: 1):
        settle_final(plan[task.method_index], outcome, scored_now=False)  # the runner: after this stream


def _needs_runner(choices: Sequence[Choice]) -> bool:
    """Whether scoring ``choices`` runs the optimizer (:func:`~harness.evaluation.runs_optimizer`;
    the runner goes through the executor, so not while a stream of fits holds it)."""
    return any(runs_optimizer(c) for c in choices)


def _search_done(m: _Method, outcomes: Sequence[FitOutcome], prepared: Sequence[ScoringSituation],
                 runner: Runner | None) -> bool:
    """Score method ``m``'s grid points on validation from their ``outcomes`` (in grid order: the
    first failure is the method's error, the curve is in grid order) and set its best combination;
    whether it is to be refitted (no failure)."""
    for combo, outcome in zip(m.combos, outcomes, strict=True):
        if outcome.error is not None:
            _fail(m, outcome.error, outcome.trace, outcome.exception)
        if m.error is not None:
            return False
        try:
            loss, n = _validation_loss(outcome.choices, prepared, runner)
        except Exception as exc:  # noqa: BLE001
            _fail(m, f"{type(exc).__name__}: {exc}", traceback.format_exc(), exc)
            return False
        entry = {"params": dict(combo), "loss_over_min_pct": loss, "n_situations": n,
                 "criterion": m.criterion, "criterion_value": loss}
        if m.criterion == "low_cost_fit_error":
            entry["criterion_value"], entry["n_rows"] = outcome.fit_error
        m.curve.append(entry)
    values = [e["criterion_value"] for e in m.curve]
    finite = [k for k, v in enumerate(values) if np.isfinite(v)]
    # strict minimum, ties keep the first in grid order; no finite value: the first combination
    m.best_combo = dict(m.curve[min(finite, key=lambda k: (values[k], k))]["params"] if finite else m.combos[0])
    return True


def evaluate_method(factory: Factory, method: str, variant: str | None, params: Mapping[str, Any],
                    grid: Mapping[str, Sequence[Any]], train: GoalTable, validation: GoalTable | None,
                    test: GoalTable, runner: Runner | None, seed: int, executor: Any = None) -> MethodResult:
    """Tune, fit and test one method (issue 7 item 2; docs/design.md §5 metric): the one-method
    case of :func:`evaluate_experiment`, except that a failure raises instead of becoming a row."""
    run = MethodRun(method, variant, dict(params or {}), dict(grid or {}))
    [(m, result)] = _evaluate_methods([(factory, run)], train, validation, test, _scoring(test), runner, seed, (),
                                      executor)
    if result.error is not None:
        raise m.exception if m.exception is not None else RuntimeError(result.error)
    return result
