"""Fixed splits: situations and goal sets read from a situations file, never sampled (issue 18 item 2).

A split with ``situations_file:`` (:class:`harness.suite.SplitSpec`) holds the situations of one
split of a ``situations.json`` (:mod:`harness.interop.situations_file`: what ``harness run`` writes
beside its results and ``harness import robometrics`` writes from a robometrics file). Its goal sets
are the file's goals, as given: no IK, no redraw; a yaw without a goal in the file is dropped as
``"not in file"``. Every check a run would otherwise fail on is made here, once, for ``harness
validate`` (:func:`read_fixed` raises :class:`FixedSplitProblem` naming the suite key at fault) and
again when the worlds are built (:func:`harness.worlds.build_worlds`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from harness.errors import BadInputError
from harness.interop.situations_file import FixedSituation, read_situations

#: The reason recorded in ``GoalSet.dropped`` for a yaw the file gives no goal for.
NOT_IN_FILE = "not in file"


class FixedSplitProblem(BadInputError):
    """A fixed split the suite cannot use; ``key`` is the split's field to point at."""

    def __init__(self, message: str, key: str = "situations_file"):
        super().__init__(message)
        self.key = key


def read_fixed(split: str, spec, robot_name: str, n_dof: int, goal_spec) -> list[FixedSituation]:
    """The situations of fixed split ``split`` (``spec.situations_file`` already an absolute path),
    renamed to ``split`` and indexed 0.. in file order, the first ``spec.count`` when given.

    Raises
    ------
    FixedSplitProblem
        The file is missing or unreadable, has no such split, is for another robot, another goal-set
        discretisation or grasp height, has fewer than ``count`` situations, or one of them has the
        wrong robot, start or goal length, yaw indices out of order, or fewer than
        ``goal_spec.min_goals`` goals. The message names the file and, where one is at fault, the
        situation.
    """
    path = Path(spec.situations_file)
    where = f"split {split!r}: situations_file {str(path)!r}"
    if not path.is_file():
        raise FixedSplitProblem(f"{where} does not exist (a relative path is read from the suite file's folder)")
    try:
        header, by_split = read_situations(path)
    except BadInputError as exc:
        raise FixedSplitProblem(f"split {split!r}: {exc}") from None
    name = spec.situations_split or split
    if name not in by_split:
        raise FixedSplitProblem(f"{where} has no split {name!r}; it has {', '.join(by_split) or '(none)'}",
                                "situations_split" if spec.situations_split else "situations_file")
    if header.get("robot") != robot_name:
        raise FixedSplitProblem(f"{where} holds situations of the {header.get('robot')!r}, the suite's robot is {robot_name!r}")
    if header.get("yaw_samples") != goal_spec.yaw_samples:
        raise FixedSplitProblem(f"{where} has goal sets of {header.get('yaw_samples')} yaw samples; the suite's "
                                f"task.goal_set.yaw_samples is {goal_spec.yaw_samples}")
    if abs(float(header.get("grasp_height", 0.0)) - goal_spec.grasp_height) > 1e-9:
        raise FixedSplitProblem(f"{where} has grasp height {header.get('grasp_height')}; the suite's "
                                f"task.goal_set.grasp_height is {goal_spec.grasp_height}")
    items = by_split[name]
    if spec.count is not None and spec.count > len(items):
        raise FixedSplitProblem(f"{where}: count {spec.count}, but its split {name!r} has {len(items)} situations",
                                "count")
    items = items[:spec.count] if spec.count is not None else items
    if not items:
        raise FixedSplitProblem(f"{where}: its split {name!r} has no situation")
    out = []
    for i, item in enumerate(items):
        at = f"{where}, situation {name}/{i}"
        s = item.situation
        if s.robot != robot_name or len(s.start) != n_dof:
            raise FixedSplitProblem(f"{at}: a start of {len(s.start)} values for the {s.robot!r}; the suite's "
                                    f"{robot_name!r} has {n_dof} joints")
        indices = [k for k, _, _ in item.goals]
        if indices != sorted(set(indices)) or any(not 0 <= k < goal_spec.yaw_samples for k in indices):
            raise FixedSplitProblem(f"{at}: goal yaw indices {indices} must ascend within 0..{goal_spec.yaw_samples - 1}")
        if any(len(q) != n_dof for _, _, q in item.goals):
            raise FixedSplitProblem(f"{at}: a goal configuration does not have {n_dof} values")
        if len(item.goals) < goal_spec.min_goals:
            raise FixedSplitProblem(f"{at}: {len(item.goals)} goals, fewer than task.goal_set.min_goals "
                                    f"({goal_spec.min_goals}); a fixed situation is never redrawn")
        out.append(FixedSituation(dataclasses.replace(s, split=split, index=i), item.goals))
    return out


def fixed_goal_set(fixed: FixedSituation, robot, goal_spec):
    """The :class:`~harness.world.goalset.GoalSet` of the file's goals (no IK)."""
    import numpy as np

    from harness.world.goalset import Goal, GoalSet, grasp_region_for

    goals = [Goal(int(k), float(yaw), np.asarray(q, dtype=float)) for k, yaw, q in fixed.goals]
    free = np.zeros(goal_spec.yaw_samples, dtype=bool)
    free[[g.yaw_index for g in goals]] = True
    return GoalSet(region=grasp_region_for(fixed.situation, goal_spec.grasp_height, robot),
                   n_yaw=goal_spec.yaw_samples, goals=goals, free=free,
                   dropped={k: NOT_IN_FILE for k in range(goal_spec.yaw_samples) if not free[k]})
