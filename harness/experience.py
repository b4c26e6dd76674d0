"""Experience: for every (situation, goal), the optimizer run from the straight line to that goal.

This is the paper's training data (Dragan, Gordon & Srinivasa 2011, §3: the final cost U of the
optimizer started at each goal of each situation) and the only expensive step of a suite, so it is
content-addressed, cached, resumable and parallel (docs/design.md §2, §7):

* :func:`make_spec` turns (situation, goal, optimizer) into a picklable :class:`RunSpec` whose
  ``key`` is the SHA-256 of canonical JSON of everything the result depends on (:func:`run_key`).
* :func:`execute_run` runs one spec, in whatever process the executor chose. Randomness comes
  only from a ``numpy.random.SeedSequence`` keyed by the run key, so a result never depends on the
  executor, the worker count or the order.
* :func:`build_experience` reuses verified rows from the :class:`~harness.store.Store`, computes
  the rest through an :mod:`executor <harness.executors>` and commits each row as it arrives;
  an interrupted build loses only the runs still in flight.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import random
import time
import traceback
import warnings
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from harness.api import FAILED_STATUSES, STATUSES, Problem, optimizer_version, optimizer_warm_up, result_extras
from harness.api import optimizer_params as optimizer_params_of
from harness.executors import Executor, RunFailure
from harness.progress import ExperienceProgress
from harness.store import RUN_COLUMNS, STORE_SCHEMA, Artifact, ArtifactWriter, Store

MAX_ERROR_CHARS = 20_000
# the longest a finished run waits for its worker to report its artifact durable before the
# driver writes the file itself and commits the row (docs/design.md §7)
DURABLE_WAIT_S = 0.5
_IDENTITY = ("situation_id", "split", "yaw_index", "yaw")  # per spec, not per key (see build_experience)


# ---------------------------------------------------------------------------------------------
# Keys
# ---------------------------------------------------------------------------------------------
def _canonical(obj: Any) -> Any:
    """JSON-ready value with floats rounded to 12 decimals (so 0.1 + 0.2 keys like 0.3) and -0 == 0."""
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_canonical(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if not math.isfinite(x):
            return repr(x)  # "nan", "inf": JSON has no such numbers
        x = round(x, 12)
        return 0.0 if x == 0 else x
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"cannot build a cache key from a value of type {type(obj).__name__}: {obj!r}")


def canonical_json(payload: Any) -> str:
    return json.dumps(_canonical(payload), sort_keys=True, separators=(",", ":"), allow_nan=False)


def trajectory_digest(trajectory: np.ndarray) -> str:
    """SHA-256 of a trajectory's shape and float64 bytes (an initial trajectory's identity)."""
    arr = np.ascontiguousarray(trajectory, dtype="<f8")
    h = hashlib.sha256(repr(arr.shape).encode())
    h.update(arr.tobytes())
    return h.hexdigest()


def init_label(init: np.ndarray | None) -> str:
    return "straight_line" if init is None else f"trajectory:{trajectory_digest(init)}"


def run_key(situation_key: str, goal_q, yaw_index: int, optimizer: str, optimizer_version: str,
            params: dict, init: np.ndarray | None, *, grasp_height: float = 0.0) -> str:
    """Content address of one optimizer run (docs/design.md §7): SHA-256 hex of canonical JSON.

    The situation enters through its own key (geometry, robot and start only, never its split or
    index), the goal through its configuration and yaw index, the optimizer through its name,
    version and complete parameters, plus the grasp height of the goal region, the initial
    trajectory and :data:`~harness.store.STORE_SCHEMA`. Python's ``hash()`` is never used: it
    changes between processes.
    """
    payload = {
        "store_schema": STORE_SCHEMA,
        "situation": situation_key,
        "goal_q": list(np.asarray(goal_q, dtype=float).ravel()),
        "yaw_index": int(yaw_index),
        "grasp_height": float(grasp_height),
        "optimizer": {"name": optimizer, "version": str(optimizer_version), "params": dict(params)},
        "init": init_label(init),
    }
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()


def run_seed(key: str) -> np.random.SeedSequence:
    """The only source of randomness of a run: a SeedSequence keyed by the run key."""
    return np.random.SeedSequence(int(key, 16))


# ---------------------------------------------------------------------------------------------
# Specs and outcomes
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RunSpec:
    """One optimizer run; picklable and small, sent as is to a worker."""

    key: str
    situation: dict                 # Situation.to_dict()
    situation_id: str
    split: str
    yaw_index: int
    yaw: float
    goal_q: tuple[float, ...]
    grasp_height: float
    optimizer: str
    optimizer_params: dict
    init: np.ndarray | None = None  # initial trajectory (nearest-neighbour baseline); None = straight line
    situation_key: str = ""
    optimizer_version: str = ""
    optimizer_origin: str = ""       # plugin module that registered the optimizer ("dist:module")


@dataclass
class RunOutcome:
    """What a worker sends back: the run-table row and the final trajectory (if any)."""

    key: str
    row: dict
    trajectory: np.ndarray | None
    cost_history: np.ndarray | None = None  # OptimizerResult.cost_history, kept in the artifact
    artifact: Artifact | None = None        # written by the worker (StoredRun) instead of the arrays
    settled: tuple[tuple[str, bool], ...] = ()  # earlier runs' artifacts (key, durable), StoredRun


@dataclass
class ExperienceSummary:
    """Counts of one :func:`build_experience` call (``leaderboard.json``'s ``dataset``)."""

    optimizer_runs: int               # runs computed by this call
    cached_runs: int                  # runs reused from the store
    failures: dict[str, int]          # failed status -> runs (computed or cached)
    wall_s: float
    runs_per_s: float                 # optimizer_runs / wall_s
    quarantined: list[str] = field(default_factory=list)  # damaged store entries set aside


@dataclass(frozen=True)
class OptimizerIdentity:
    """What a run key records of its optimizer: the plugin's name and origin, its version, and all
    its parameters, defaults included (:func:`optimizer_identity`)."""

    name: str
    given: dict      # the parameters it was built with
    origin: str
    version: str
    params: dict     # all of them, defaults included


def optimizer_identity(plugins, optimizer_name: str, optimizer_params: dict) -> OptimizerIdentity:
    """Look the optimizer up and build it once to read its version and effective parameters.

    The same for every spec of a suite, so a caller making many specs computes it once and passes
    it to :func:`make_spec`: the lookup and scikit-learn's ``get_params`` cost ~0.5 ms, which the
    driver paid for each of fig9_main's 7,381 runs while the workers waited.
    """
    entry = plugins.get("optimizers", optimizer_name)
    optimizer = entry.factory(**optimizer_params)
    return OptimizerIdentity(optimizer_name, dict(optimizer_params), entry.origin, optimizer_version(optimizer),
                             optimizer_params_of(optimizer, optimizer_params))


def make_spec(situation, goal, grasp_height: float, optimizer_name: str, optimizer_params: dict,
              plugins, init: np.ndarray | None = None, identity: OptimizerIdentity | None = None) -> RunSpec:
    """The spec of the run of ``optimizer_name`` on ``situation`` towards ``goal``.

    ``plugins`` is the driver's :class:`~harness.plugins.PluginManager` (the optimizer's version
    and default parameters go into the key); ``init`` an optional (T', n) initial trajectory;
    ``identity`` the :func:`optimizer_identity` of ``optimizer_name`` and ``optimizer_params``, if
    the caller has it (else it is computed here).
    """
    if identity is None:
        identity = optimizer_identity(plugins, optimizer_name, optimizer_params)
    elif identity.name != optimizer_name or identity.given != dict(optimizer_params):
        raise ValueError(f"make_spec: the identity given is that of {identity.name!r} with {identity.given}, "
                         f"not of {optimizer_name!r} with {dict(optimizer_params)}")
    version, params = identity.version, identity.params
    init_arr = None if init is None else np.array(init, dtype=float, copy=True)
    situation_key = situation.key()
    goal_q = tuple(float(x) for x in np.asarray(goal.q, dtype=float).ravel())
    key = run_key(situation_key, goal_q, goal.yaw_index, optimizer_name, version, params, init_arr,
                  grasp_height=grasp_height)
    return RunSpec(
        key=key, situation=situation.to_dict(), situation_id=situation.situation_id, split=situation.split,
        yaw_index=int(goal.yaw_index), yaw=float(goal.yaw), goal_q=goal_q, grasp_height=float(grasp_height),
        optimizer=optimizer_name, optimizer_params=dict(optimizer_params), init=init_arr,
        situation_key=situation_key, optimizer_version=version, optimizer_origin=identity.origin,
    )


def _row(spec: RunSpec, **values: Any) -> dict:
    row = {
        "run_key": spec.key, "situation_id": spec.situation_id, "situation_key": spec.situation_key,
        "split": spec.split, "yaw_index": spec.yaw_index, "yaw": spec.yaw, "final_yaw": math.nan,
        "goal_q": json.dumps(list(spec.goal_q)), "cost": math.nan, "cost_prior": math.nan,
        "cost_obstacle": math.nan, "status": "error", "iterations": 0, "wall_s": 0.0,
        "collision_free": False, "artifact": "", "checksum": "", "error": "",
        "optimizer": spec.optimizer, "optimizer_version": spec.optimizer_version,
        "init": init_label(spec.init),
    }
    row.update(values)
    return row


# ---------------------------------------------------------------------------------------------
# In the worker
# ---------------------------------------------------------------------------------------------
_WORLDS: dict[tuple[str, float], tuple] = {}  # per process: (situation, robot, scene, region)
_MAX_WORLDS = 64


def _world(spec: RunSpec) -> tuple:
    """Situation, robot, scene and grasp region of a spec, built once per process and situation
    (the robot model itself is cached by ``load_robot``)."""
    cache_key = (spec.situation_key or json.dumps(spec.situation, sort_keys=True), spec.grasp_height)
    hit = _WORLDS.get(cache_key)
    if hit is None:
        from harness.world.goalset import grasp_region_for
        from harness.world.robot import load_robot
        from harness.world.situations import Situation

        situation = Situation.from_dict(spec.situation)
        robot = load_robot(situation.robot)
        hit = (situation, robot, situation.scene(), grasp_region_for(situation, spec.grasp_height, robot))
        if len(_WORLDS) >= _MAX_WORLDS:
            _WORLDS.pop(next(iter(_WORLDS)), None)  # another thread may have evicted it first
        _WORLDS[cache_key] = hit
    return hit


_FACTORIES: dict[tuple[str, str], Any] = {}  # per process: (optimizer name, origin) -> factory


def _optimizer_factory(name: str, origin: str):
    """The optimizer's factory, loading only the plugin module that registered it.

    Loading every entry point (learners import torch) would cost each worker seconds and
    hundreds of MB; the driver recorded where the optimizer came from (``Entry.origin``,
    ``"distribution:module"``) and the worker registers just that module, through the same
    :meth:`~harness.plugins.PluginManager.register_module` path. An origin that is not an
    importable module falls back to the full entry-point scan.
    """
    hit = _FACTORIES.get((name, origin))
    if hit is not None:
        return hit
    import importlib

    from harness.plugins import PluginManager, get_plugin_manager

    factory = None
    target = origin.split(":", 1)[1] if ":" in origin else origin
    if target:
        module_name, _, attr = target.partition(":")
        try:
            obj = importlib.import_module(module_name)
            obj = getattr(obj, attr) if attr else obj
            manager = PluginManager(strict=True)
            manager.register_module(obj, name=f"worker:{module_name}", origin=origin)
            factory = manager.get("optimizers", name).factory
        except Exception:  # noqa: BLE001 - fall back to discovering everything
            factory = None
    if factory is None:
        with warnings.catch_warnings():
            # the driver already reported broken plugins; every worker repeating it is noise
            warnings.simplefilter("ignore", RuntimeWarning)
            factory = get_plugin_manager().get("optimizers", name).factory
    _FACTORIES[(name, origin)] = factory
    return factory


_SEEDABLE: dict[Any, bool] = {}  # per process: factory -> takes a ``random_state`` parameter


def _make_optimizer(spec: RunSpec, seed: int):
    """A fresh optimizer (no state carried between runs); an unset ``random_state`` gets the run's seed."""
    factory = _optimizer_factory(spec.optimizer, spec.optimizer_origin)
    seedable = _SEEDABLE.get(factory)
    if seedable is None:
        import inspect

        try:
            seedable = "random_state" in inspect.signature(factory).parameters
        except (TypeError, ValueError):  # a builtin or C factory without a signature
            seedable = False
        _SEEDABLE[factory] = seedable
    params = dict(spec.optimizer_params)
    if seedable and params.get("random_state") is None:
        params["random_state"] = seed
    return factory(**params)


def execute_run(spec: RunSpec) -> RunOutcome:
    """Run one spec and describe the outcome as a run-table row (never raises for a bad run).

    An exception in the world model or the optimizer gives status ``error`` with the traceback
    in ``error``; a non-finite cost gives ``diverged``. The run's seed (``random_state`` of an
    optimizer that has one and leaves it unset, and numpy's/Python's legacy global generators
    for the duration of the call) derives from the run key alone.
    """
    t0 = time.perf_counter()
    seed = int(run_seed(spec.key).generate_state(1)[0])
    try:
        situation, robot, scene, region = _world(spec)
        optimizer = _make_optimizer(spec, seed)
        problem = Problem(robot=robot, scene=scene, start=np.asarray(situation.start, dtype=float),
                          goal=np.asarray(spec.goal_q, dtype=float), region=region)
        np_state, py_state = np.random.get_state(), random.getstate()
        np.random.seed(seed)
        random.seed(seed)
        try:
            result = optimizer.solve(problem, init=None if spec.init is None else np.array(spec.init))
        finally:
            np.random.set_state(np_state)
            random.setstate(py_state)
    except Exception:  # noqa: BLE001 - a failing run is a row with status "error", never a crash
        return RunOutcome(spec.key, _row(spec, status="error", wall_s=time.perf_counter() - t0,
                                         error=traceback.format_exc()[-MAX_ERROR_CHARS:]), None)
    return _outcome(spec, result, robot, region, t0)


class StoredRun:
    """:func:`execute_run` that also writes the run's artifact into the store directory
    ``directory``, in the worker (docs/design.md §7; issue 19 item 3).

    For an executor whose workers share the driver's files (``Executor.reads_driver_files``).
    Serialising, hashing and the two fsyncs of each artifact then happen in the workers, in
    parallel, the file work in the background while the next run computes
    (:class:`~harness.store.ArtifactWriter`); the driver verifies the file and commits the row
    once a later outcome of the same process lists the run as durable in ``settled``. The outcome
    carries the artifact's bytes instead of the arrays, so the driver can still write the file.
    """

    def __init__(self, directory: str):
        self.directory = directory

    def __call__(self, spec: RunSpec) -> RunOutcome:
        outcome = execute_run(spec)
        writer = ArtifactWriter.for_process()
        artifact = None
        if outcome.trajectory is not None:
            artifact = writer.write(self.directory, spec.key, outcome.trajectory, outcome.cost_history)
        return RunOutcome(outcome.key, outcome.row, None, None, artifact, writer.settled(self.directory))

    def __repr__(self) -> str:
        return f"StoredRun({self.directory!r})"


def warm_up_run(spec: RunSpec) -> None:
    """Once per worker process, before its first run (the executor's ``warm_up``):
    import the optimizer's plugin, build the robot model and the first scene, and let the
    plugin compile its kernels, so that the first run's time limit and wall time measure the
    run only.

    A plugin opts in with a ``warm_up(robot_name)`` on its optimizer factory
    (:func:`harness.api.optimizer_warm_up`; e.g. numba kernels compiled or loaded from their cache).
    """
    situation = _world(spec)[0]
    factory = _optimizer_factory(spec.optimizer, spec.optimizer_origin)
    hook = optimizer_warm_up(factory)
    if hook is not None:
        hook(situation.robot)




def _outcome(spec: RunSpec, result, robot, region, t0: float) -> RunOutcome:
    extras = result_extras(result)
    error = extras["message"]
    traj = None
    try:
        traj = np.array(result.trajectory, dtype=np.float64)
        if traj.ndim != 2 or traj.shape[1] != robot.n_dof or traj.shape[0] < 2:
            raise ValueError(f"the optimizer returned a trajectory of shape {traj.shape}, "
                             f"expected (T >= 2, {robot.n_dof})")
        cost, prior, obstacle = (float(result.cost), float(result.cost_prior), float(result.cost_obstacle))
        status = str(result.status)
        if status not in STATUSES:
            raise ValueError(f"the optimizer returned the unknown status {status!r}; known: {', '.join(STATUSES)}")
    except Exception:  # noqa: BLE001 - a malformed result is that run's error
        return RunOutcome(spec.key, _row(spec, status="error", wall_s=time.perf_counter() - t0,
                                         error=traceback.format_exc()[-MAX_ERROR_CHARS:]), None)
    if not (math.isfinite(cost) and np.isfinite(traj).all()):
        status = "diverged"
        error = error or f"non-finite cost {cost!r} or trajectory"
    goal = np.asarray(extras["goal"] if extras["goal"] is not None else traj[-1], dtype=float)
    final_yaw = math.nan
    if region is not None and np.isfinite(goal).all():
        try:
            final_yaw = float(region.yaw_of(robot, goal))
        except Exception:  # noqa: BLE001 - a diagnostic column must not fail the run
            final_yaw = math.nan
    row = _row(
        spec, final_yaw=final_yaw, goal_q=json.dumps([float(x) for x in goal]), cost=cost, cost_prior=prior,
        cost_obstacle=obstacle, status=status, iterations=int(result.iterations),
        wall_s=float(extras["wall_s"] if extras["wall_s"] is not None else time.perf_counter() - t0),
        collision_free=bool(result.collision_free) and status not in FAILED_STATUSES, error=error,
    )
    history = extras["cost_history"]
    return RunOutcome(spec.key, row, traj, None if history is None else np.asarray(history, dtype=float))


# ---------------------------------------------------------------------------------------------
# In the driver
# ---------------------------------------------------------------------------------------------
def _failure_row(spec: RunSpec, failure: RunFailure) -> dict:
    return _row(spec, status=failure.status, error=failure.message[-MAX_ERROR_CHARS:])


def build_experience(specs: list[RunSpec], store: Store, executor: Executor, fresh: bool = False,
                     progress: bool | None = None, timeout_s: float = 120, retries: int = 1,
                     ) -> tuple[pd.DataFrame, ExperienceSummary]:
    """The run table of ``specs``: cached rows reused, missing runs computed and committed.

    Parameters
    ----------
    specs
        Runs to have; several specs may share a key (the run is done once).
    store, executor
        Where rows live and where runs execute.
    fresh
        Recompute every run and replace what is stored.
    progress
        ``None``: a bar on a terminal, log lines otherwise; ``False``: silent.
    timeout_s, retries
        Per-run time limit, and extra attempts of a run whose worker died.

    Returns
    -------
    table : DataFrame
        One row per spec, in spec order, columns :data:`~harness.store.RUN_COLUMNS`.
    summary : ExperienceSummary

    Each row is committed as soon as its run finishes (a run whose worker writes its artifact, once
    the worker reports the file durable, or after ``DURABLE_WAIT_S`` by the driver's own write); on
    ``KeyboardInterrupt`` the committed rows
    stay and the exception propagates (the CLI exits 130). Crashed and timed-out runs are in the
    table but not stored, so the next build tries them again.
    """
    t0 = time.monotonic()
    unique: dict[str, RunSpec] = {}
    for spec in specs:
        unique.setdefault(spec.key, spec)
    rows: dict[str, dict] = {}
    quarantined_before = len(store.quarantined)
    computed = cached = 0
    # outcomes whose artifact a worker is still making durable (StoredRun), oldest first, with
    # the time each arrived: none waits longer than DURABLE_WAIT_S for its worker's report
    waiting: dict[str, tuple[RunOutcome, float]] = {}
    settled: dict[str, bool] = {}  # reported before their own outcome arrived (any order is fine)

    def commit(outcome: RunOutcome, on_disk: bool) -> None:
        nonlocal computed
        row = store.commit(outcome.row, outcome.trajectory, replace=fresh, cost_history=outcome.cost_history,
                           artifact=outcome.artifact, durable=on_disk)
        rows[outcome.key] = row
        computed += 1
        bar.computed(row["status"])

    with ExperienceProgress(len(unique), enabled=progress) as bar:
        def missing():
            # checked at submission time: a run another driver committed meanwhile is not redone
            nonlocal cached
            for key, spec in unique.items():
                if not fresh:
                    row = store.get(key)
                    if row is not None:
                        rows[key] = row
                        cached += 1
                        bar.cached(row["status"])
                        continue
                yield spec

        # workers that share the driver's files write the artifacts themselves (StoredRun)
        run = StoredRun(os.path.abspath(store.directory)) if executor.reads_driver_files else execute_run
        max_waiting = 4 * executor.default_window
        try:
            for spec, result in executor.run(run, missing(), window=executor.default_window,
                                             timeout_s=timeout_s, retries=retries, warm_up=warm_up_run):
                if not isinstance(result, RunOutcome):
                    failure = result if isinstance(result, RunFailure) else RunFailure(
                        "error", f"the executor returned {type(result).__name__}, not a RunOutcome")
                    rows[spec.key] = _failure_row(spec, failure)
                    computed += 1
                    bar.computed(rows[spec.key]["status"])
                    continue
                for key, on_disk in result.settled:
                    if key in waiting:
                        commit(waiting.pop(key)[0], on_disk)
                    else:
                        settled[key] = on_disk
                if result.artifact is None or not result.artifact.staged:
                    commit(result, False)
                elif result.key in settled:
                    commit(result, settled.pop(result.key))
                else:
                    waiting[result.key] = (result, time.monotonic())
                # a finished run is committed promptly even when its worker's report is late (a
                # slow disk, a long next run) or never comes: the driver then writes the file itself
                now = time.monotonic()
                while waiting:
                    key, (outcome, arrived) = next(iter(waiting.items()))
                    if len(waiting) <= max_waiting and now - arrived < DURABLE_WAIT_S:
                        break
                    del waiting[key]
                    commit(outcome, False)
        except BaseException:
            # interrupted: the finished runs still waiting are stored as far as possible
            for outcome, _ in waiting.values():
                with contextlib.suppress(Exception):
                    commit(outcome, False)
            raise
        # a worker with no later run (the last ones, or one that crashed) never reports: the
        # driver writes those few artifacts itself from the bytes it holds
        for outcome, _ in waiting.values():
            commit(outcome, False)

    records = []
    for spec in specs:
        record = dict(rows[spec.key])
        # a key names the geometry, not where it appears: the same situation in two splits
        # shares the run but each spec keeps its own identity columns
        record.update({c: getattr(spec, c) for c in _IDENTITY})
        records.append(record)
    table = pd.DataFrame.from_records(records, columns=list(RUN_COLUMNS))
    wall = time.monotonic() - t0
    failures = Counter(r["status"] for r in rows.values() if r["status"] in FAILED_STATUSES)
    summary = ExperienceSummary(
        optimizer_runs=computed, cached_runs=cached, failures=dict(sorted(failures.items())), wall_s=wall,
        runs_per_s=computed / wall if wall > 0 else 0.0,
        quarantined=[str(p) for p in store.quarantined[quarantined_before:]],
    )
    return table, summary
