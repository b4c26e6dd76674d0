"""A small real workload for experience tests: sampled situations, hand-made goals, the fake optimizer.

Goals are not solved by IK (the fake optimizer does not need them to be reachable); everything
else (situations, scenes, grasp regions, run keys, store, executors) is the real thing.
"""

from __future__ import annotations

import numpy as np

FAKE = "fake_optimizer"


def situations(n: int, seed: int = 0, split: str = "train"):
    from harness.suite import SplitSpec
    from harness.world.robot import load_robot
    from harness.world.situations import sample_situations

    return sample_situations(split, SplitSpec(count=n, seed=seed), load_robot("panda"))


def goals(situation, n_goals: int):
    from harness.world.goalset import Goal

    start = np.asarray(situation.start, dtype=float)
    return [Goal(yaw_index=i, yaw=float(2 * np.pi * i / n_goals),
                 q=start + 0.05 * (i + 1) * np.linspace(1.0, -1.0, start.size)) for i in range(n_goals)]


def specs(plugins, n_situations: int = 3, n_goals: int = 4, seed: int = 0, split: str = "train", **params):
    from harness.experience import make_spec

    return [make_spec(s, g, 0.0, FAKE, dict(params), plugins)
            for s in situations(n_situations, seed, split) for g in goals(s, n_goals)]
