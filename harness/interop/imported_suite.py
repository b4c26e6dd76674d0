"""The suite ``harness import robometrics FILE --out DIR`` writes beside ``DIR/situations.json``.

Its splits are fixed (``situations_file: situations.json``, :mod:`harness.fixed_splits`), one per
problem set an experiment uses, named as the problem set; one experiment ``main``; the methods of
``scenarios/quickstart.yaml`` (every built-in learner in both variants, then the baselines).
"""

from __future__ import annotations

import re
from typing import Sequence

from harness.errors import BadInputError

#: The suite's methods: scenarios/quickstart.yaml's list (a test keeps the two equal).
DEFAULT_METHODS: list[dict] = [
    *({"learner": name, "variants": ["vanilla", "data_efficient"]}
      for name in ("svm", "ioc", "linear_regression", "gaussian_process", "neural_net", "ranking")),
    *({"learner": name} for name in ("random", "nearest_neighbour", "nearest_neighbour_goal", "oracle",
                                     "shortest_distance", "cheapest_straight_line")),
]
DEFAULT_MIN_GOALS = 3  # GoalSetSpec's default


def choose_sets(sets: Sequence[str], train: str | None, validation: str | None, test: str | None
                ) -> tuple[str, str | None, str]:
    """``(train, validation, test)`` problem sets: the ones named, else with two or more sets the first
    trains and the last tests (with exactly three, the middle one validates)."""
    for role, name in (("--train", train), ("--validation", validation), ("--test", test)):
        if name is not None and name not in sets:
            raise BadInputError(f"{role} {name!r}: the file has no such problem set; it has {', '.join(sets)}")
    if train is None or test is None:
        if len(sets) < 2:
            raise BadInputError(f"the file has one problem set ({sets[0]!r}); name the training and test sets "
                                "with --train and --test (they may be the same set)")
        train = sets[0] if train is None else train
        test = sets[-1] if test is None else test
        if validation is None and len(sets) == 3 and sets[1] not in (train, test):
            validation = sets[1]
    return train, validation, test


def suite_name(stem: str) -> str:
    """A valid suite name (``[A-Za-z0-9_.-]+``) from a file name."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", stem).strip("-") or "imported"


def suite_document(name: str, source: str, robot: str, yaw_samples: int, grasp_height: float,
                   ik_restarts: int, min_goals: int, train: str, validation: str | None, test: str) -> dict:
    """The suite as a plain dict (dumped to YAML by the command)."""
    roles = [r for r in (train, validation, test) if r is not None]
    experiment = {"name": "main", "train": train, **({"validation": validation} if validation else {}), "test": test}
    return {
        "name": name,
        "description": f"Fixed situations imported from the robometrics file {source} by `harness import robometrics`.",
        "robot": robot,
        "task": {"goal_set": {"yaw_samples": int(yaw_samples), "grasp_height": float(grasp_height),
                              "ik_restarts": int(ik_restarts), "min_goals": int(min_goals)}},
        "splits": {s: {"situations_file": "situations.json"} for s in dict.fromkeys(roles)},
        "experiments": [experiment],
        "methods": [dict(m) for m in DEFAULT_METHODS],
    }
