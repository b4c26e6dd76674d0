"""Situations with their scenes and goal sets, as every command sees them.

``harness run``, ``inspect`` and ``render`` all build situations here, so they agree on which
situations a split holds. A sampled situation whose goal set keeps fewer than
``task.goal_set.min_goals`` goals is redrawn (``sample_situation(..., attempt=k)``), as the paper
only used situations with collision-free goals; a split whose draws keep failing is an error that
names it. Goal sets (IK) are cached as JSON under the cache directory, keyed by content.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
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


def goal_set_of(situation, robot, spec, cache: Path | None):
    """The situation's goal set, from the cache when present (IK restarts seeded by its key)."""
    from harness.world.goalset import Goal, GoalSet, build_goal_set, grasp_region_for

    path = cache / f"{_goalset_key(situation, spec)}.json" if cache else None
    if path is not None and path.exists():
        try:
            d = json.loads(path.read_text())
            return GoalSet(
                region=grasp_region_for(situation, spec.grasp_height, robot), n_yaw=int(d["n_yaw"]),
                goals=[Goal(int(g["yaw_index"]), float(g["yaw"]), np.asarray(g["q"], dtype=float))
                       for g in d["goals"]],
                free=np.asarray(d["free"], dtype=bool),
                dropped={int(k): str(v) for k, v in d["dropped"].items()},
            )
        except (ValueError, KeyError, TypeError, OSError):
            pass  # an unreadable entry is recomputed and overwritten
    gs = build_goal_set(robot, situation.scene(), np.asarray(situation.start), n_yaw=spec.yaw_samples,
                        grasp_height=spec.grasp_height, ik_restarts=spec.ik_restarts,
                        seed=int(situation.key()[:8], 16))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(_to_json(gs)))
        os.replace(tmp, path)
    return gs


def build_world(split: str, spec, index: int, robot, goal_spec, cache: Path | None = None) -> World:
    """Situation ``index`` of a split, redrawn until its goal set keeps ``goal_spec.min_goals``."""
    from harness.world.situations import sample_situation

    reasons: dict[str, int] = {}
    for attempt in range(MAX_REDRAWS + 1):
        situation = sample_situation(split, spec, robot, index, attempt=attempt)
        gs = goal_set_of(situation, robot, goal_spec, cache)
        if len(gs.goals) >= goal_spec.min_goals:
            return World(situation, situation.scene(), gs, redraws=attempt)
        for reason in gs.dropped.values():
            reasons[reason] = reasons.get(reason, 0) + 1
    common = ", ".join(f"{r} ({n})" for r, n in sorted(reasons.items(), key=lambda kv: -kv[1])[:4])
    raise SceneError(
        f"split {split!r}, situation {index}: {MAX_REDRAWS + 1} draws in a row kept fewer than "
        f"{goal_spec.min_goals} of {goal_spec.yaw_samples} goals (dropped: {common}); "
        f"move the target closer or the clutter further away"
    )


def build_worlds(suite, robot, cache_dir: Path | str | None, splits: list[str] | None = None,
                 executor=None) -> dict[str, list[World]]:
    """Every situation of the named splits (default: those the experiments use).

    ``executor`` (a :mod:`harness.executors` executor) is accepted so the goal sets can be built
    in parallel; this implementation builds them in the driver.
    """
    from harness.world.situations import check_split

    cache = Path(cache_dir) / "goalsets" if cache_dir else None
    worlds: dict[str, list[World]] = {}
    for split in splits or suite.used_splits():
        spec = suite.splits[split]
        check_split(split, spec, robot)
        worlds[split] = [build_world(split, spec, i, robot, suite.task.goal_set, cache) for i in range(spec.count)]
    return worlds
