"""The goal sets of fig9_main's situations: the fast construction against the plain reference (issue 19
item 3; the situations_and_goal_sets stage of ``harness run scenarios/fig9_main.yaml``).

- ``test_goal_set_reference``: :func:`tests.world.goalset_reference.build_goal_set`, the code before
  the speed-ups (commit c91956e), on 12 situations of the train and test splits in turn;
- ``test_goal_set_fast``: :func:`harness.world.goalset.build_goal_set` on the same situations;
- ``test_sample_situation``: drawing one situation (the driver's share of the stage);
- ``test_interleaved_ratio``: reference and fast path alternated situation by situation, the best
  of three each, so the ratio holds under a varying load (the two benchmarks above run minutes apart);
- ``test_ik_interleaved``: every IK solve of these goal sets replayed through the reference's plain
  loop and :func:`harness.world.ik.solve_ik` in turn, nine rounds, CPU time per iteration (best round);
- ``test_same_goal_sets``: the fast path's goal sets are the reference's on these situations (the
  same kept yaws and reasons, the configurations to 1e-9: ``tests.world.ik_agreement``), and every
  IK solve has the reference's verdict and iteration count.

The summary prints the medians and the ratios. Run with ``python -m pytest
benchmarks/test_goalset_bench.py -q -p no:cacheprovider``.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from harness.suite import load_suite
from harness.world import goalset
from harness.world.goalset import build_goal_set
from harness.world.ik import solve_ik
from harness.world.robot import load_robot
from harness.world.situations import sample_situation
from harness.worlds import _ik_seed
from tests.world import goalset_reference as reference
from tests.world.ik_agreement import goal_set_problems, solve_problems

RESULTS: dict[str, float] = {}
PER_SPLIT = 6


@pytest.fixture(scope="module")
def world():
    robot = load_robot("panda")
    suite = load_suite("scenarios/fig9_main.yaml")
    spec = suite.task.goal_set
    situations = [sample_situation(split, suite.splits[split], robot, i)
                  for i in range(PER_SPLIT) for split in ("train", "test")]
    calls = [((robot, s.scene(), np.asarray(s.start)),
              {"n_yaw": spec.yaw_samples, "grasp_height": spec.grasp_height, "ik_restarts": spec.ik_restarts,
               "seed": _ik_seed(s)}) for s in situations]
    build_goal_set(*calls[0][0], **calls[0][1])       # the first call loads meshes and margins
    return robot, suite, calls


def _cycle(benchmark, fn, n, key):
    it = itertools.cycle(range(1 << 30))
    benchmark.pedantic(fn, setup=lambda: ((next(it) % n,), {}), rounds=3 * n, iterations=1, warmup_rounds=1)
    RESULTS[key] = 1e3 * benchmark.stats.stats.median


def test_goal_set_reference(benchmark, world):
    _, _, calls = world
    _cycle(benchmark, lambda i: reference.build_goal_set(*calls[i][0], **calls[i][1]), len(calls), "reference_ms")


def test_goal_set_fast(benchmark, world):
    _, _, calls = world
    _cycle(benchmark, lambda i: build_goal_set(*calls[i][0], **calls[i][1]), len(calls), "fast_ms")


def test_sample_situation(benchmark, world):
    robot, suite, _ = world
    _cycle(benchmark, lambda i: sample_situation("train", suite.splits["train"], robot, i), 12, "sample_ms")


def test_interleaved_ratio(world):
    _, _, calls = world
    best = {(name, clock): [] for name in ("reference", "fast") for clock in ("wall", "cpu")}
    for args, kw in calls:
        times = {key: [] for key in best}
        for _ in range(3):
            for name, fn in (("reference", reference.build_goal_set), ("fast", build_goal_set)):
                w0, c0 = time.perf_counter(), time.process_time()
                fn(*args, **kw)
                times[(name, "cpu")].append(time.process_time() - c0)
                times[(name, "wall")].append(time.perf_counter() - w0)
        for key, values in times.items():
            best[key].append(min(values))
    for (name, clock), values in best.items():      # CPU time: less sensitive to the other agents' load
        RESULTS[f"interleaved_{name}_{clock}_ms"] = 1e3 * float(np.mean(values))


@pytest.fixture(scope="module")
def ik_calls(world, monkeypatch_module):
    """Every solve_ik call (arguments, result) the fast goal sets of these situations make."""
    _, _, calls = world
    recorded = []

    def record(robot, R, p, q0, **kw):
        res = solve_ik(robot, R, p, q0, **kw)
        recorded.append(((robot, np.array(R), np.array(p), np.array(q0)), kw, res))
        return res

    monkeypatch_module.setattr(goalset, "solve_ik", record)
    for args, kw in calls:
        goalset.build_goal_set(*args, **kw)
    monkeypatch_module.undo()
    return recorded


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_ik_interleaved(ik_calls):
    best = {"reference": np.inf, "fast": np.inf}
    for _ in range(9):
        for name, fn in (("reference", reference.solve_ik), ("fast", solve_ik)):
            c0 = time.process_time()
            for args, kw, _ in ik_calls:
                fn(*args, **kw)
            best[name] = min(best[name], time.process_time() - c0)
    iterations = sum(res.iterations for _, _, res in ik_calls)
    RESULTS["ik_solves"], RESULTS["ik_iterations"] = len(ik_calls), iterations
    for name, s in best.items():
        RESULTS[f"ik_{name}_us"] = 1e6 * s / iterations


def test_same_goal_sets(world, ik_calls):
    _, _, calls = world
    for args, kw in calls:
        problems = goal_set_problems(build_goal_set(*args, **kw), reference.build_goal_set(*args, **kw))
        assert not problems, problems
    for args, kw, res in ik_calls:
        problems = solve_problems(res, reference.solve_ik(*args, **kw))
        assert not problems, problems


@pytest.fixture(scope="module", autouse=True)
def _summary():
    yield
    r = RESULTS
    stamp = time.strftime("%Y-%m-%d %H:%M")
    print()
    if {"reference_ms", "fast_ms"} <= r.keys():
        print(f"[{stamp}] goal set (16 yaws, fig9_main train+test): reference {r['reference_ms']:.1f} ms, "
              f"fast {r['fast_ms']:.1f} ms median ({r['reference_ms'] / r['fast_ms']:.2f}x)"
              + (f"; sampling a situation {r['sample_ms']:.1f} ms" if "sample_ms" in r else ""))
    if "ik_fast_us" in r:
        print(f"[{stamp}] IK, {r['ik_solves']} solves / {r['ik_iterations']} iterations replayed in turn, best of 9 "
              f"(cpu time): reference {r['ik_reference_us']:.2f} us, fast {r['ik_fast_us']:.2f} us per iteration "
              f"({r['ik_reference_us'] / r['ik_fast_us']:.2f}x)")
    for clock in ("wall", "cpu"):
        if f"interleaved_fast_{clock}_ms" in r:
            ref, fast = r[f"interleaved_reference_{clock}_ms"], r[f"interleaved_fast_{clock}_ms"]
            print(f"[{stamp}] interleaved, best of 3 per situation ({clock} time): reference {ref:.1f} ms, "
                  f"fast {fast:.1f} ms mean ({ref / fast:.2f}x)")
