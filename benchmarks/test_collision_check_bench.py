"""The python-fcl check of a final trajectory: the full dense check against the culled one (issue 19
item 1), on the final trajectories of Goal Set CHOMP runs in the benchmarks' cluttered scene.

- ``test_check_full``: every row of ``densify(trajectory, 0.02)`` through the numpy broad phase and
  the narrow phase (the plain reference: what the check did before any culling).
- ``test_check_culled_numpy``: the numpy culling (``harness.world.collision_reference``), which
  densifies only the segments the grown spheres cannot clear -- the fast path before issue 19.
- ``test_check_culled``: :meth:`CollisionChecker.trajectory_first_contact`, the same culling compiled
  (``harness.world.cull``) with runs of segments cleared by one hull distance (same verdict as the
  full check, tested in tests/world/test_allowed_contact.py).
- ``test_hull_stage_two_ended``: the culled check with the self-collision hull stage as it is
  (a run of segments also cleared by the hull distances at its two ends) against the one-ended
  rule it replaced (kept here), alternated in one process so that other load hits both alike;
  also how many python-fcl distances each asks for.

The summary prints the speed-up and the share of a Goal Set CHOMP run the culled check takes
(target: at most 25 %). Run with ``python -m pytest benchmarks/test_collision_check_bench.py
--benchmark-only -q``.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp

from harness.api import Problem
from harness.world.collision import CollisionChecker, densify
from harness.world.collision_reference import ReferenceCollisionChecker
from harness.world.contact import in_approach
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot

RESULTS: dict[str, float] = {}


@pytest.fixture(scope="module")
def finals(cluttered_scene):
    robot = load_robot("panda")
    goal_set = build_goal_set(robot, cluttered_scene, robot.nominal, n_yaw=16)
    opt = GoalSetChomp()
    results = [opt.solve(Problem(robot, cluttered_scene, robot.nominal, g.q, goal_set.region)) for g in goal_set.goals]
    checker = CollisionChecker(robot, cluttered_scene)
    RESULTS["run_ms"] = 1e3 * float(np.median([r.wall_s for r in results]))
    return checker, [r.trajectory for r in results], opt.target_approach_fraction


@pytest.fixture(scope="module")
def reference(finals):
    checker = finals[0]
    return ReferenceCollisionChecker(checker.robot, checker.scene)


def _full(checker, traj, approach_fraction):
    dense, tau = densify(traj, 0.02, return_times=True)
    return checker.first_collision(dense, True, True, in_approach(tau, approach_fraction))


def _cycle(benchmark, fn, key):
    it = itertools.cycle(range(1 << 30))
    benchmark.pedantic(fn, setup=lambda: ((next(it),), {}), rounds=60, iterations=1, warmup_rounds=3)
    RESULTS[key] = 1e3 * benchmark.stats.stats.median


def test_check_full(benchmark, finals, reference):
    _, trajs, a = finals
    _cycle(benchmark, lambda i: _full(reference, trajs[i % len(trajs)], a), "full_ms")


def test_check_culled_numpy(benchmark, finals, reference):
    _, trajs, a = finals
    _cycle(benchmark, lambda i: reference.trajectory_first_contact(trajs[i % len(trajs)], 0.02, approach_fraction=a),
           "culled_numpy_ms")


def test_check_culled(benchmark, finals):
    checker, trajs, a = finals
    _cycle(benchmark, lambda i: checker.trajectory_first_contact(trajs[i % len(trajs)], 0.02, approach_fraction=a),
           "culled_ms")


def _one_ended_hull_cleared(checker):
    """CollisionChecker._hull_cleared as it was before the two-ended runs (dc21e00), bound to ``checker``."""
    import fcl

    def hull_cleared(n, R, P, todo, moves):
        g = checker.geometry
        i, j = checker._pairs[n]
        oi, oj = g.objects[i], g.objects[j]
        req = fcl.DistanceRequest()
        dist: dict[int, float] = {}

        def at(t: int) -> float:
            if t not in dist:
                oi.setTransform(fcl.Transform(R[t, i], P[t, i]))
                oj.setTransform(fcl.Transform(R[t, j], P[t, j]))
                dist[t] = fcl.distance(oi, oj, req, fcl.DistanceResult())
            return dist[t]

        out = np.zeros(len(todo), dtype=bool)
        t = 0
        while t < len(todo):
            if not todo[t]:
                t += 1
                continue
            d = at(t)
            if d > 0.0:
                travelled, e = 0.0, t
                while e < len(todo) and travelled + moves[e] < d:
                    travelled += moves[e]
                    out[e] = True
                    e += 1
                if e > t:
                    t = e
                    continue
                out[t] = at(t + 1) > 0.0 and d + dist[t + 1] > moves[t]
            t += 1
        return out

    return hull_cleared


def test_hull_stage_two_ended(benchmark, finals):
    import fcl

    from harness.world import collision

    checker, trajs, a = finals
    one_ended = CollisionChecker(checker.robot, checker.scene)
    one_ended._hull_cleared = _one_ended_hull_cleared(one_ended)

    def sweep(c):
        return [c.trajectory_first_contact(traj, 0.02, approach_fraction=a) for traj in trajs]

    assert sweep(one_ended) == sweep(checker)
    benchmark.pedantic(sweep, args=(checker,), rounds=20, iterations=1, warmup_rounds=1)
    calls = {}
    real = collision.fcl.distance
    for name, c in (("one", one_ended), ("two", checker)):
        count = [0]

        def counted(*args, count=count):
            count[0] += 1
            return real(*args)

        collision.fcl.distance = counted
        try:
            sweep(c)
        finally:
            collision.fcl.distance = real
        calls[name] = count[0] / len(trajs)
    assert fcl.distance is real
    times = {"one": [], "two": []}
    for r in range(20):
        for name in (("one", "two") if r % 2 else ("two", "one")):
            t0 = time.perf_counter()
            sweep(one_ended if name == "one" else checker)
            times[name].append((time.perf_counter() - t0) / len(trajs))
    RESULTS["hull_one_ms"], RESULTS["hull_two_ms"] = (1e3 * float(np.median(times[k])) for k in ("one", "two"))
    RESULTS["hull_one_calls"], RESULTS["hull_two_calls"] = calls["one"], calls["two"]


def test_verdicts_agree(finals, reference):
    checker, trajs, a = finals
    for traj in trajs:
        _, tau = densify(traj, 0.02, return_times=True)
        row = _full(reference, traj, a)
        got = checker.trajectory_first_contact(traj, 0.02, approach_fraction=a)[0]
        assert got == (None if row < 0 else float(tau[row]))


@pytest.fixture(scope="module", autouse=True)
def _summary():
    yield
    if {"full_ms", "culled_ms"} <= RESULTS.keys():
        t0 = time.strftime("%Y-%m-%d %H:%M")
        numpy = RESULTS.get("culled_numpy_ms", float("nan"))
        print(f"\n[{t0}] final-trajectory check: full {RESULTS['full_ms']:.2f} ms, culled (numpy) {numpy:.2f} ms, "
              f"culled (compiled) {RESULTS['culled_ms']:.2f} ms median ({RESULTS['full_ms'] / RESULTS['culled_ms']:.1f}x "
              f"the full check, {numpy / RESULTS['culled_ms']:.1f}x the numpy culling); "
              f"a whole Goal Set CHOMP run {RESULTS.get('run_ms', float('nan')):.1f} ms median, so the "
              f"check is {100 * RESULTS['culled_ms'] / RESULTS.get('run_ms', float('nan')):.0f} % of it")
    if "hull_two_ms" in RESULTS:
        print(f"hull stage, alternated: the check {RESULTS['hull_one_ms']:.3f} ms with the one-ended rule, "
              f"{RESULTS['hull_two_ms']:.3f} ms two-ended ({RESULTS['hull_two_ms'] / RESULTS['hull_one_ms']:.2f}); "
              f"python-fcl distances per trajectory {RESULTS['hull_one_calls']:.1f} -> {RESULTS['hull_two_calls']:.1f}")
