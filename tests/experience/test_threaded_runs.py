"""Runs side by side in threads of one process (a dask worker with ``nthreads > 1``) give exactly
the rows they give one at a time: nothing a process shares between runs is written by two
threads at once (docs/design.md §7)."""

from __future__ import annotations

import sys
import threading

import numpy as np

from harness.experience import execute_run, make_spec

COLUMNS = ("cost", "cost_prior", "cost_obstacle", "status", "iterations", "final_yaw", "goal_q", "collision_free")


def _specs():
    from harness.plugins import get_plugin_manager
    from harness.suite import SplitSpec
    from harness.world.goalset import build_goal_set
    from harness.world.robot import load_robot
    from harness.world.situations import sample_situations

    plugins, robot, specs = get_plugin_manager(), load_robot("panda"), []
    for situation in sample_situations("train", SplitSpec(count=2, seed=11), robot):
        goal_set = build_goal_set(robot, situation.scene(), np.asarray(situation.start), n_yaw=8, seed=0)
        specs += [make_spec(situation, g, 0.0, "goalset_chomp", {"n_waypoints": 32, "max_iterations": 80}, plugins)
                  for g in goal_set.goals[:4]]
    return specs


def _row(spec):
    row = execute_run(spec).row
    return tuple(row[c] for c in COLUMNS)


def test_runs_in_four_threads_at_once_give_the_rows_of_one_at_a_time():
    specs = _specs()
    assert len(specs) >= 6
    alone = [_row(s) for s in specs]
    together: dict[int, list] = {}
    start = threading.Barrier(4)

    def worker(k: int) -> None:
        start.wait()
        # every thread runs every spec, in its own order, so the threads' kinematics interleave
        order = list(range(len(specs)))[k:] + list(range(len(specs)))[:k]
        together[k] = [(i, _row(specs[i])) for i in order for _ in range(3)]

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter can: races show up
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    for k in range(4):
        for i, row in together[k]:
            assert row == alone[i], f"thread {k}, spec {i}"
