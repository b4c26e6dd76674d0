"""How the Goal Set CHOMP defaults were chosen: quality and speed of parameter variants on sampled
situations (the figures quoted in plugins/optimizers/README.md and the Chomp docstring).

Situations: 16 from the default split (seed 1001) and 8 from a test-like split (seed 1003, larger
start perturbation, fig9_main's test target region, 2-4 clutter objects), 16 yaw samples,
every kept goal run from its straight line. Reported per variant: iterations (median, p90, max),
solve wall time (median, includes the python-fcl check), the fraction of collision-free results,
how often the cheapest goal's result is collision free, the per-situation cost spread
(max/min - 1, median) and the statuses.

Run with ``python benchmarks/optimizer_defaults.py`` (about a minute on one core).
"""

from __future__ import annotations

import time

import numpy as np
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp

from harness.api import Problem
from harness.suite import SplitSpec
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.situations import sample_situations

VARIANTS = {
    "defaults": {},
    "MoveIt weights (λ 0.1, ε 0.2)": {"smoothness_cost_weight": 0.1, "learning_rate": 0.24, "collision_clearance": 0.2},
    "λ 0.1": {"smoothness_cost_weight": 0.1, "learning_rate": 0.24},
    "λ 0.01": {"smoothness_cost_weight": 0.01, "learning_rate": 2.4},
    "ε 0.05": {"collision_clearance": 0.05},
    "ε 0.2": {"collision_clearance": 0.2},
    "no decay": {"learning_rate_decay": 1.0},
    "tolerance 1e-3, 200 it (earlier default)": {"convergence_tolerance": 1e-3, "max_iterations": 200},
    "allowed contact only at the goal waypoint (a = 1e-9)": {"target_approach_fraction": 1e-9},
}


def problems():
    robot = load_robot("panda")
    splits = [
        ("train", SplitSpec(count=16, seed=1001)),
        ("test", SplitSpec(count=8, seed=1003, start={"perturbation": 0.3},
                           target={"x": [0.44, 0.52], "y": [-0.05, 0.25]},
                           clutter={"count": [2, 4], "size": [0.04, 0.12]})),
    ]
    out = []
    for name, spec in splits:
        for situation in sample_situations(name, spec, robot):
            scene, start = situation.scene(), np.asarray(situation.start, dtype=float)
            goal_set = build_goal_set(robot, scene, start, n_yaw=16)
            out.append([Problem(robot, scene, start, g.q, goal_set.region) for g in goal_set.goals])
    return out


def evaluate(situations, params) -> str:
    opt = GoalSetChomp(**params)
    its, walls, free, statuses, spreads, best_free = [], [], [], {}, [], []
    for goals in situations:
        results = [opt.solve(p) for p in goals]
        for r in results:
            its.append(r.iterations)
            walls.append(r.wall_s)
            free.append(r.collision_free)
            statuses[r.status] = statuses.get(r.status, 0) + 1
        if results:
            costs = np.array([r.cost for r in results])
            spreads.append(costs.max() / costs.min() - 1)
            best_free.append(results[int(np.argmin(costs))].collision_free)
    return (f"iterations {np.median(its):.0f}/{np.percentile(its, 90):.0f}/{max(its)} | "
            f"solve {1e3 * np.median(walls):.1f} ms | collision free {np.mean(free):.0%}, "
            f"best goal {np.mean(best_free):.0%} | spread {np.median(spreads):.0%} | {statuses}")


if __name__ == "__main__":
    situations = problems()
    print(f"{len(situations)} situations, {sum(map(len, situations))} runs per variant")
    for name, params in VARIANTS.items():
        t0 = time.perf_counter()
        line = evaluate(situations, params)
        print(f"{name:32s} {line} ({time.perf_counter() - t0:.0f} s)", flush=True)
