"""The IK loop of :mod:`harness.world.ik` (preallocated buffers, bound ufuncs, np.clip's ufunc) gives
bit for bit what the plain loop of tests/world/goalset_reference.py gives: the same q bits, the same
error, the same iteration count and verdict, on every IK solve the goal sets of fig9_main situations
make (successes, stalls and attempts that run out of iterations alike)."""

import numpy as np
import pytest

from harness.suite import load_suite
from harness.world import goalset
from harness.world.robot import load_robot
from harness.world.situations import sample_situation
from harness.worlds import _ik_seed
from tests.world import goalset_reference as reference


def same_bits(a, b) -> bool:
    """Bitwise equality of two float arrays (signed zeros and NaN payloads included)."""
    a, b = np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def ik_calls():
    """Every solve_ik call (arguments and result) of the goal sets of 3 train and 3 test situations."""
    robot = load_robot("panda")
    suite = load_suite("scenarios/fig9_main.yaml")
    spec = suite.task.goal_set
    calls = []
    solve = goalset.solve_ik

    def record(robot, R, p, q0, **kw):
        res = solve(robot, R, p, q0, **kw)
        calls.append((np.array(R), np.array(p), np.array(q0), kw, res))
        return res

    mp = pytest.MonkeyPatch()
    mp.setattr(goalset, "solve_ik", record)
    try:
        for split in ("train", "test"):
            for i in range(3):
                s = sample_situation(split, suite.splits[split], robot, i)
                goalset.build_goal_set(robot, s.scene(), np.asarray(s.start), n_yaw=spec.yaw_samples,
                                       grasp_height=spec.grasp_height, ik_restarts=spec.ik_restarts, seed=_ik_seed(s))
    finally:
        mp.undo()
    return robot, calls


def test_same_bits_as_the_plain_loop(ik_calls):
    robot, calls = ik_calls
    outcomes = set()
    for R, p, q0, kw, res in calls:
        ref = reference.solve_ik(robot, R, p, q0, **kw)
        assert (res.success, res.iterations) == (ref.success, ref.iterations)
        assert same_bits(res.q, ref.q) and same_bits(res.error, ref.error)
        outcomes.add((res.success, res.iterations == kw["max_iterations"]))
    # successes, stalls and attempts cut off by max_iterations all occur
    assert {(True, False), (False, False), (False, True)} <= outcomes


def test_the_result_is_a_fresh_array(ik_calls):
    # q is updated in place inside the loop: the returned array must be the caller's own, not the
    # seed and not shared between calls
    robot, calls = ik_calls
    R, p, q0, kw, _ = calls[0]
    seed = q0.copy()
    a = goalset.solve_ik(robot, R, p, seed, **kw)
    b = goalset.solve_ik(robot, R, p, seed, **kw)
    assert same_bits(seed, q0) and a.q is not b.q and not np.shares_memory(a.q, seed)
    assert same_bits(a.q, b.q)


def test_same_bits_catches_what_array_equal_does_not():
    assert np.array_equal([0.0], [-0.0]) and not same_bits([0.0], [-0.0])
