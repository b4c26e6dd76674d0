"""How the convergence defaults were chosen: the optimizer's noise floor and run time per variant.

The noise floor (harness/noise_floor.py) is the relative change of a final cost when the straight
line it starts from is bent by a small bump (0.05 rad by default, ``--amplitude``); a leaderboard cannot resolve differences
below it. For each variant of the stopping rule this script solves a fixed sample of (situation,
goal) pairs twice, from the straight line and from the bumped one, and prints the median and 90th
percentile of 100 |U' - U| / U, the median and 90th-percentile iterations and solve time, and how
far the final costs lie above those of a very tight run (tolerance 1e-7, 3000 iterations): the
convergence gap.

Situations: 12 from the suite defaults (seed 1001) and 8 test-like (seed 1003: larger start
perturbation, up to 4 clutter objects), 16 yaw samples, 60 pairs drawn with seed 0.

    python benchmarks/noise_floor_defaults.py [--amplitude RAD] [VARIANT-SUBSTRING ...]
"""

from __future__ import annotations

import sys
import time

import numpy as np
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp

from harness.api import Problem
from harness.noise_floor import DEFAULT_AMPLITUDE, perturbed_line
from harness.suite import SplitSpec
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.situations import sample_situations

VARIANTS = {
    "tol 1e-3, 200 it (the earlier default)": {"convergence_tolerance": 1e-3, "max_iterations": 200},
    "tol 1e-4, 500 it": {"convergence_tolerance": 1e-4, "max_iterations": 500},
    "tol 1e-5, 1000 it (default)": {"convergence_tolerance": 1e-5, "max_iterations": 1000},
    "tol 1e-5, 1000 it, decay 0.7": {"convergence_tolerance": 1e-5, "max_iterations": 1000,
                                     "learning_rate_decay": 0.7},
    "tol 1e-6, 2000 it": {"convergence_tolerance": 1e-6, "max_iterations": 2000},
}
TIGHT = {"convergence_tolerance": 1e-7, "max_iterations": 3000}


def pairs(n_pairs: int = 60, seed: int = 0, amplitude: float = DEFAULT_AMPLITUDE):
    robot = load_robot("panda")
    splits = [
        ("train", SplitSpec(count=12, seed=1001)),
        ("test", SplitSpec(count=8, seed=1003, start={"perturbation": 0.3}, clutter={"count": [2, 4]})),
    ]
    problems = []
    for name, spec in splits:
        for situation in sample_situations(name, spec, robot):
            scene, start = situation.scene(), np.asarray(situation.start, dtype=float)
            goal_set = build_goal_set(robot, scene, start, n_yaw=16)
            problems += [Problem(robot, scene, start, g.q, goal_set.region) for g in goal_set.goals]
    rng = np.random.default_rng(seed)
    picks = sorted(rng.choice(len(problems), size=min(n_pairs, len(problems)), replace=False))
    bumps = [perturbed_line(problems[i].start, problems[i].goal, 64, amplitude, rng) for i in picks]
    return [problems[i] for i in picks], bumps


def evaluate(problems, bumps, params, tight_costs=None) -> tuple[str, np.ndarray]:
    opt = GoalSetChomp(**params)
    base = [opt.solve(p) for p in problems]
    bumped = [opt.solve(p, init=b) for p, b in zip(problems, bumps)]
    u = np.array([r.cost for r in base])
    v = np.array([r.cost for r in bumped])
    rel = 100 * np.abs(v - u) / u
    its = np.array([r.iterations for r in base])
    wall = np.array([r.wall_s for r in base]) * 1e3
    free = np.mean([r.collision_free for r in base])
    line = (f"noise median {np.median(rel):.3f} % p90 {np.percentile(rel, 90):.3f} % | "
            f"iterations {np.median(its):.0f}/{np.percentile(its, 90):.0f} | "
            f"solve {np.median(wall):.1f}/{np.percentile(wall, 90):.1f} ms | collision free {free:.0%}")
    if tight_costs is not None:
        gap = 100 * (u - tight_costs) / tight_costs
        line += f" | gap to tight median {np.median(gap):.3f} % p90 {np.percentile(gap, 90):.3f} %"
    return line, u


if __name__ == "__main__":
    args = sys.argv[1:]
    amplitude = float(args.pop(args.index("--amplitude") + 1)) if "--amplitude" in args else DEFAULT_AMPLITUDE
    args = [a for a in args if a != "--amplitude"]
    problems, bumps = pairs(amplitude=amplitude)
    print(f"{len(problems)} pairs, bump amplitude {amplitude} rad", flush=True)
    _, tight = evaluate(problems, bumps, TIGHT)
    only = args
    for name, params in VARIANTS.items():
        if only and not any(o in name for o in only):
            continue
        t0 = time.perf_counter()
        line, _ = evaluate(problems, bumps, params, tight)
        print(f"{name:34s} {line} ({time.perf_counter() - t0:.0f} s)", flush=True)
