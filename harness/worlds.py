"""Worlds from a suite: the situations of its splits with their scenes and goal sets.

``harness run``, ``inspect`` and ``render`` all build worlds here, and only here, so they agree on
which situations a split holds and read the same goal-set cache (docs/design.md §2, §7). The
world model (:mod:`harness.world`) knows nothing of suites; this module is where a suite's split
and goal-set parameters meet it.

A sampled situation whose goal set keeps fewer than ``task.goal_set.min_goals`` goals is redrawn
(``sample_situation(..., attempt=k)``), as the paper only used situations with collision-free
goals; after :data:`MAX_REDRAWS` redraws the split is an error that names the situation and the
commonest drop reasons. One loop does the redraws, one round of draws at a time (round ``k``
holds the situations whose first ``k`` draws kept too few goals), whether the goal sets are
solved in the driver or through an executor. IK is seeded by the situation's content key alone,
so the worlds are the same for any executor, worker count and order; only the driver reads and
writes the cache, ``CACHE/goalsets/<key>.json`` keyed by the situation and the goal-set
parameters.

A fixed split (``situations_file:``, :mod:`harness.fixed_splits`) is not sampled: its worlds are
the file's situations with the file's goals (no IK, no cache, never redrawn). Its situations keep
their geometry, so their optimizer runs have the keys the same situations had when sampled.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from harness.errors import SceneError

# 2: the compiled IK (harness/world/ik.py), whose goal configurations differ from pinocchio's loop
# in their last bits; a version-1 entry would mix the two in one cache
GOALSET_CACHE_VERSION = 2
MAX_REDRAWS = 25


@dataclass
class World:
    """One situation with its scene and goal set; ``redraws`` counts the draws it replaced."""

    situation: Any          # harness.world.situations.Situation
    scene: Any              # harness.world.scene.Scene
    goal_set: Any           # harness.world.goalset.GoalSet
    redraws: int = 0


# ---------------------------------------------------------------------------------------------
# The goal-set cache
# ---------------------------------------------------------------------------------------------
def _goalset_key(situation, spec) -> str:
    payload = {"situation": json.loads(situation.canonical_json()),
               "goal_set": spec.model_dump(mode="json", exclude={"min_goals"}),
               "version": GOALSET_CACHE_VERSION}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _to_json(gs) -> dict:
    return {
        "n_yaw": gs.n_yaw,
        "goals": [{"yaw_index": g.yaw_index, "yaw": g.yaw, "q": [float(x) for x in g.q]} for g in gs.goals],
        "free": [bool(x) for x in gs.free],
        "dropped": {str(k): v for k, v in gs.dropped.items()},
    }


def _from_json(d: dict, situation, robot, spec):
    """The goal set a :func:`_to_json` dict describes (floats round-trip exactly through JSON)."""
    from harness.world.goalset import Goal, GoalSet, grasp_region_for

    return GoalSet(
        region=grasp_region_for(situation, spec.grasp_height, robot), n_yaw=int(d["n_yaw"]),
        goals=[Goal(int(g["yaw_index"]), float(g["yaw"]), np.asarray(g["q"], dtype=float)) for g in d["goals"]],
        free=np.asarray(d["free"], dtype=bool),
        dropped={int(k): str(v) for k, v in d["dropped"].items()},
    )


def _cache_path(situation, spec, cache: Path | None) -> Path | None:
    return cache / f"{_goalset_key(situation, spec)}.json" if cache else None


def _read_cached(path: Path | None) -> dict | None:
    """The cached goal set's JSON at ``path``, or None when there is none (or it is unreadable)."""
    if path is None or not path.exists():
        return None
    try:
        d = json.loads(path.read_text())
        if not isinstance(d, dict) or not {"n_yaw", "goals", "free", "dropped"} <= d.keys():
            return None
        return d
    except (ValueError, OSError):
        return None  # an unreadable entry is recomputed and overwritten


def _write_cached(path: Path | None, d: dict) -> None:
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(d))
    os.replace(tmp, path)


def _ik_seed(situation) -> int:
    return int(situation.key()[:8], 16)


def goal_set_for(situation, robot, goal_spec=None):
    """The situation's goal set with a suite's goal-set parameters (:class:`harness.suite.GoalSetSpec`;
    its defaults when None), computed without a cache; IK restarts are seeded by the situation's key.

    Raises
    ------
    SceneError
        Naming the split and situation, if every goal is dropped.
    """
    from harness.suite import GoalSetSpec
    from harness.world.goalset import build_goal_set, require_goals

    g = goal_spec or GoalSetSpec()
    gs = build_goal_set(robot, situation.scene(), np.asarray(situation.start), n_yaw=g.yaw_samples,
                        grasp_height=g.grasp_height, ik_restarts=g.ik_restarts, seed=_ik_seed(situation))
    return require_goals(gs, situation)


# ---------------------------------------------------------------------------------------------
# One draw's goal set, in a worker or in the driver
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GoalSetTask:
    """One draw of one situation whose goal set is not cached: what a worker needs for its IK."""

    split: str
    index: int
    attempt: int
    situation: Any          # harness.world.situations.Situation
    yaw_samples: int
    grasp_height: float
    ik_restarts: int
    seed: int


def _solve(task: GoalSetTask, robot) -> dict:
    from harness.world.goalset import build_goal_set

    gs = build_goal_set(robot, task.situation.scene(), np.asarray(task.situation.start),
                        n_yaw=task.yaw_samples, grasp_height=task.grasp_height,
                        ik_restarts=task.ik_restarts, seed=task.seed)
    return _to_json(gs)


def solve_goal_set(task: GoalSetTask) -> dict:
    """Worker side: the goal set of ``task.situation`` as its cache JSON (see :func:`_to_json`)."""
    from harness.world.robot import load_robot

    return _solve(task, load_robot(task.situation.robot))


def warm_up_goal_set(task: GoalSetTask) -> None:
    """Once per worker: load the robot model and the IK and collision modules, and the IK kernel
    (numba: loaded from its on-disk cache, ~0.1 s, or compiled into it, ~3 s, on a checkout's
    first run), so that no goal set's time includes it."""
    import harness.world.goalset  # noqa: F401
    from harness.world.ik import solve_ik
    from harness.world.robot import load_robot

    robot = load_robot(task.situation.robot)
    solve_ik(robot, np.eye(3), np.zeros(3), robot.nominal, max_iterations=1)



#: ``solve(tasks) -> (task, cache JSON or RunFailure)`` pairs, in any order
Solver = Callable[[Iterable[GoalSetTask]], Iterator[tuple[GoalSetTask, Any]]]


def _in_driver(robot) -> Solver:
    def solve(tasks):
        for task in tasks:
            yield task, _solve(task, robot)

    return solve


def _through(executor, retries: int) -> Solver:
    def solve(tasks):
        with contextlib.closing(executor.run(solve_goal_set, tasks, retries=retries, warm_up=warm_up_goal_set)) as results:
            yield from results

    return solve


# ---------------------------------------------------------------------------------------------
# The redraw loop
# ---------------------------------------------------------------------------------------------
@dataclass
class _Draws:
    """Progress of one (split, index): its current draw and the reasons earlier draws lost goals."""

    split: str
    spec: Any
    index: int
    attempt: int = 0
    reasons: dict[str, int] = field(default_factory=dict)


def _redraws_exhausted(d: _Draws, goal_spec) -> SceneError:
    common = ", ".join(f"{r} ({n})" for r, n in sorted(d.reasons.items(), key=lambda kv: -kv[1])[:4])
    return SceneError(
        f"split {d.split!r}, situation {d.index}: {MAX_REDRAWS + 1} draws in a row kept fewer than "
        f"{goal_spec.min_goals} of {goal_spec.yaw_samples} goals (dropped: {common}); "
        f"move the target closer or the clutter further away"
    )


def _build(suite, robot, targets: list[tuple[str, int]], cache: Path | None, solve: Solver) -> dict[tuple[str, int], World]:
    """The worlds of ``targets`` ((split, index) pairs, in the order errors are reported)."""
    from harness.executors import RunFailure
    from harness.world.situations import sample_situation

    goal_spec = suite.task.goal_set
    order = {t: k for k, t in enumerate(targets)}
    done: dict[tuple[str, int], World] = {}
    exhausted: dict[tuple[str, int], _Draws] = {}

    def settle(d: _Draws, situation, cached: dict, later: list[_Draws]) -> None:
        gs = _from_json(cached, situation, robot, goal_spec)
        if len(gs.goals) >= goal_spec.min_goals:
            done[(d.split, d.index)] = World(situation, situation.scene(), gs, redraws=d.attempt)
            return
        for reason in gs.dropped.values():
            d.reasons[reason] = d.reasons.get(reason, 0) + 1
        d.attempt += 1
        if d.attempt <= MAX_REDRAWS:
            later.append(d)
        else:
            exhausted[(d.split, d.index)] = d

    def tasks(draws: list[_Draws], waiting: dict, later: list[_Draws]):
        """The round's draws not in the cache, sampled lazily: workers start on the first while the
        driver samples the rest (a situation's sampling, with its collision checks, takes ~5 ms)."""
        for d in draws:
            situation = sample_situation(d.split, d.spec, robot, d.index, attempt=d.attempt)
            path = _cache_path(situation, goal_spec, cache)
            cached = _read_cached(path)
            if cached is not None:
                settle(d, situation, cached, later)
                continue
            waiting[(d.split, d.index)] = (d, situation, path)
            yield GoalSetTask(d.split, d.index, d.attempt, situation, goal_spec.yaw_samples,
                              goal_spec.grasp_height, goal_spec.ik_restarts, _ik_seed(situation))

    todo = [_Draws(split, suite.splits[split], i) for split, i in targets]
    while todo:  # one round per draw number
        later: list[_Draws] = []
        waiting: dict[tuple[str, int], tuple[_Draws, Any, Path | None]] = {}
        failures: list[tuple[GoalSetTask, Any]] = []
        with contextlib.closing(solve(tasks(todo, waiting, later))) as results:
            for task, result in results:
                if isinstance(result, RunFailure):
                    failures.append((task, result))
                    continue
                d, situation, path = waiting[(task.split, task.index)]
                _write_cached(path, result)
                settle(d, situation, result, later)
        if failures:  # the first in target order, whatever order the workers finished in
            task, failure = min(failures, key=lambda f: order[(f[0].split, f[0].index)])
            others = f" ({len(failures) - 1} other situation(s) failed too)" if len(failures) > 1 else ""
            raise SceneError(
                f"split {task.split!r}, situation {task.index}: building its goal set (IK, draw "
                f"{task.attempt}) failed in the executor ({failure.status}){others}:\n{failure.message}"
            )
        todo = sorted(later, key=lambda d: order[(d.split, d.index)])  # rounds independent of finishing order
    for t in targets:  # the first exhausted situation in target order
        if t in exhausted:
            raise _redraws_exhausted(exhausted[t], goal_spec)
    return done


def _goalset_cache(cache_dir: Path | str | None) -> Path | None:
    return Path(cache_dir) / "goalsets" if cache_dir else None


def _solver(suite, robot, executor):
    if executor is None:
        return _in_driver(robot)
    return _through(executor, suite.execution.retries)


def build_worlds(suite, robot, cache_dir: Path | str | None, splits: list[str] | None = None,
                 executor=None) -> dict[str, list[World]]:
    """Every situation of the named splits (default: those the experiments use).

    Every split is checked first (:func:`~harness.world.situations.check_split`), so a split no
    situation can satisfy fails before any IK runs. ``cache_dir`` is the run cache (goal sets live
    in its ``goalsets/``; None: no cache). With ``executor`` (a :mod:`harness.executors` executor)
    the goal sets missing from the cache are solved through it, in parallel; without one, in the
    driver. Both give the same worlds. A goal-set task that fails in the executor (an exception, a
    crashed worker) raises :class:`SceneError` naming the split and situation.
    """
    from harness.world.situations import check_split

    names = list(splits or suite.used_splits())
    fixed = {split: _fixed_worlds(suite, robot, split) for split in names if suite.splits[split].fixed}
    sampled = [split for split in names if split not in fixed]
    for split in sampled:
        check_split(split, suite.splits[split], robot)
    targets = [(split, i) for split in sampled for i in range(suite.splits[split].count)]
    done = _build(suite, robot, targets, _goalset_cache(cache_dir), _solver(suite, robot, executor))
    return {split: fixed[split] if split in fixed else [done[(split, i)] for i in range(suite.splits[split].count)]
            for split in names}


def _fixed_worlds(suite, robot, split: str) -> list[World]:
    """The worlds of a split read from a situations file (:func:`harness.fixed_splits.read_fixed`)."""
    from harness.fixed_splits import fixed_goal_set, read_fixed

    goal_spec = suite.task.goal_set
    return [World(f.situation, f.situation.scene(), fixed_goal_set(f, robot, goal_spec))
            for f in read_fixed(split, suite.splits[split], robot.name, robot.n_dof, goal_spec)]


def build_world(suite, robot, split: str, index: int, cache_dir: Path | str | None) -> World:
    """Situation ``index`` of ``split`` alone, exactly as :func:`build_worlds` builds it (same draws,
    same cache), for the commands that show one situation (``inspect --situation``, ``render``)."""
    from harness.world.situations import check_split

    if suite.splits[split].fixed:
        return _fixed_worlds(suite, robot, split)[index]
    check_split(split, suite.splits[split], robot)
    done = _build(suite, robot, [(split, index)], _goalset_cache(cache_dir), _in_driver(robot))
    return done[(split, index)]
