"""Situations with their scenes and goal sets, as every command sees them.

``harness run``, ``inspect`` and ``render`` all build situations here, so they agree on which
situations a split holds. A sampled situation whose goal set keeps fewer than
``task.goal_set.min_goals`` goals is redrawn (``sample_situation(..., attempt=k)``), as the paper
only used situations with collision-free goals; a split whose draws keep failing is an error that
names it. Goal sets (IK) are cached as JSON under the cache directory, keyed by content.

With an executor, :func:`build_worlds` solves the goal sets of every situation not in the cache
through it, one round of draws at a time (round ``k`` holds the situations whose first ``k``
draws kept too few goals). IK is seeded by the situation's key alone, so the goal sets, and the
worlds, are the same as the serial path's for any worker count and order; only the driver reads
and writes the cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import SceneError

GOALSET_CACHE_VERSION = 1
MAX_REDRAWS = 25


@dataclass
class World:
    """One situation with its scene and goal set."""

    situation: Any
    scene: Any
    goal_set: Any
    redraws: int = 0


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


def _read_cached(path: Path | None, situation, robot, spec):
    """The cached goal set at ``path``, or None when there is none (or it is unreadable)."""
    if path is None or not path.exists():
        return None
    try:
        return _from_json(json.loads(path.read_text()), situation, robot, spec)
    except (ValueError, KeyError, TypeError, OSError):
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


def goal_set_of(situation, robot, spec, cache: Path | None):
    """The situation's goal set, from the cache when present (IK restarts seeded by its key)."""
    from harness.world.goalset import build_goal_set

    path = _cache_path(situation, spec, cache)
    gs = _read_cached(path, situation, robot, spec)
    if gs is not None:
        return gs
    gs = build_goal_set(robot, situation.scene(), np.asarray(situation.start), n_yaw=spec.yaw_samples,
                        grasp_height=spec.grasp_height, ik_restarts=spec.ik_restarts, seed=_ik_seed(situation))
    _write_cached(path, _to_json(gs))
    return gs


def _redraws_exhausted(split: str, index: int, reasons: dict[str, int], goal_spec) -> SceneError:
    common = ", ".join(f"{r} ({n})" for r, n in sorted(reasons.items(), key=lambda kv: -kv[1])[:4])
    return SceneError(
        f"split {split!r}, situation {index}: {MAX_REDRAWS + 1} draws in a row kept fewer than "
        f"{goal_spec.min_goals} of {goal_spec.yaw_samples} goals (dropped: {common}); "
        f"move the target closer or the clutter further away"
    )


def _count_reasons(reasons: dict[str, int], gs) -> None:
    for reason in gs.dropped.values():
        reasons[reason] = reasons.get(reason, 0) + 1


def build_world(split: str, spec, index: int, robot, goal_spec, cache: Path | None = None) -> World:
    """Situation ``index`` of a split, redrawn until its goal set keeps ``goal_spec.min_goals``."""
    from harness.world.situations import sample_situation

    reasons: dict[str, int] = {}
    for attempt in range(MAX_REDRAWS + 1):
        situation = sample_situation(split, spec, robot, index, attempt=attempt)
        gs = goal_set_of(situation, robot, goal_spec, cache)
        if len(gs.goals) >= goal_spec.min_goals:
            return World(situation, situation.scene(), gs, redraws=attempt)
        _count_reasons(reasons, gs)
    raise _redraws_exhausted(split, index, reasons, goal_spec)


# ---------------------------------------------------------------------------------------------
# Goal sets through an executor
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


def solve_goal_set(task: GoalSetTask) -> dict:
    """Worker side: the goal set of ``task.situation`` as its cache JSON (see :func:`_to_json`)."""
    from harness.world.goalset import build_goal_set
    from harness.world.robot import load_robot

    situation = task.situation
    gs = build_goal_set(load_robot(situation.robot), situation.scene(), np.asarray(situation.start),
                        n_yaw=task.yaw_samples, grasp_height=task.grasp_height, ik_restarts=task.ik_restarts,
                        seed=task.seed)
    return _to_json(gs)


def _warm_up(task: GoalSetTask) -> None:
    """Once per worker: load the robot model and the IK and collision modules."""
    import harness.world.goalset  # noqa: F401
    from harness.world.robot import load_robot

    load_robot(task.situation.robot)


solve_goal_set.warm_up = _warm_up  # type: ignore[attr-defined]


@dataclass
class _Draws:
    """Progress of one (split, index): its current draw and the reasons earlier draws lost goals."""

    split: str
    spec: Any
    index: int
    attempt: int = 0
    reasons: dict[str, int] = field(default_factory=dict)


def _build_through(executor, suite, robot, names: list[str], cache: Path | None) -> dict[str, list[World]]:
    from harness.executors import RunFailure
    from harness.world.situations import sample_situation

    goal_spec = suite.task.goal_set
    retries = int(getattr(getattr(suite, "execution", None), "retries", 0) or 0)
    order = {name: k for k, name in enumerate(names)}
    done: dict[tuple[str, int], World] = {}
    exhausted: dict[tuple[str, int], _Draws] = {}

    def settle(d: _Draws, situation, gs, later: list[_Draws]) -> None:
        if len(gs.goals) >= goal_spec.min_goals:
            done[(d.split, d.index)] = World(situation, situation.scene(), gs, redraws=d.attempt)
            return
        _count_reasons(d.reasons, gs)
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
            gs = _read_cached(path, situation, robot, goal_spec)
            if gs is not None:
                settle(d, situation, gs, later)
                continue
            waiting[(d.split, d.index)] = (d, situation, path)
            yield GoalSetTask(d.split, d.index, d.attempt, situation, goal_spec.yaw_samples,
                              goal_spec.grasp_height, goal_spec.ik_restarts, _ik_seed(situation))

    todo = [_Draws(split, suite.splits[split], i) for split in names for i in range(suite.splits[split].count)]
    while todo:  # one round per draw number
        later: list[_Draws] = []
        waiting: dict[tuple[str, int], tuple[_Draws, Any, Path | None]] = {}
        failures: list[tuple[GoalSetTask, RunFailure]] = []
        with contextlib.closing(executor.run(solve_goal_set, tasks(todo, waiting, later), retries=retries)) as results:
            for task, result in results:
                if isinstance(result, RunFailure):
                    failures.append((task, result))
                    continue
                d, situation, path = waiting[(task.split, task.index)]
                _write_cached(path, result)
                settle(d, situation, _from_json(result, situation, robot, goal_spec), later)
        if failures:  # the first in split order, whatever order the workers finished in
            task, failure = min(failures, key=lambda f: (order[f[0].split], f[0].index))
            others = f" ({len(failures) - 1} other situation(s) failed too)" if len(failures) > 1 else ""
            raise SceneError(
                f"split {task.split!r}, situation {task.index}: building its goal set (IK, draw "
                f"{task.attempt}) failed in the executor ({failure.status}){others}:\n{failure.message}"
            )
        todo = sorted(later, key=lambda d: (order[d.split], d.index))  # rounds independent of finishing order
    for split in names:  # the first failing situation in split order, as the serial path reports it
        for i in range(suite.splits[split].count):
            if (split, i) in exhausted:
                raise _redraws_exhausted(split, i, exhausted[(split, i)].reasons, goal_spec)
    return {split: [done[(split, i)] for i in range(suite.splits[split].count)] for split in names}


def build_worlds(suite, robot, cache_dir: Path | str | None, splits: list[str] | None = None,
                 executor=None) -> dict[str, list[World]]:
    """Every situation of the named splits (default: those the experiments use).

    Every split is checked first (:func:`~harness.world.situations.check_split`), so a split no
    situation can satisfy fails before any IK runs. With ``executor`` (a
    :mod:`harness.executors` executor) the goal sets missing from the cache are built through it,
    in parallel; without one, in the driver. Both give the same worlds. A goal-set task that fails
    in the executor (an exception, a crashed worker) raises :class:`SceneError` naming the split and
    situation.
    """
    from harness.world.situations import check_split

    cache = Path(cache_dir) / "goalsets" if cache_dir else None
    names = list(splits or suite.used_splits())
    for split in names:
        check_split(split, suite.splits[split], robot)
    if executor is not None:
        return _build_through(executor, suite, robot, names, cache)
    return {split: [build_world(split, suite.splits[split], i, robot, suite.task.goal_set, cache)
                    for i in range(suite.splits[split].count)] for split in names}
