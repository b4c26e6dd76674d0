"""The compiled IK loop of :mod:`harness.world.ik` against pinocchio: its logarithm and the
logarithm's Jacobian are pinocchio's ``log6`` and ``Jlog6`` (general, small-angle and near-π
rotations), and every IK solve the goal sets of fig9_main situations make (successes, stalls and
attempts that run out of iterations alike) has the plain pinocchio loop's verdict and iteration
count, and its configuration to 1e-9 (tests/world/ik_agreement.py)."""

import numpy as np
import pinocchio as pin
import pytest

from harness.suite import load_suite
from harness.world import goalset, ik
from harness.world.robot import load_robot
from harness.world.situations import sample_situation
from harness.worlds import _ik_seed
from tests.world import goalset_reference as reference
from tests.world.ik_agreement import same_bits, solve_problems


def _poses(kind: str, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        if kind == "general":
            yield pin.SE3.Random()
        elif kind == "small":  # the Taylor branches (θ below eps^(1/3) and eps^(1/4)) and their edges
            yield pin.exp6(pin.Motion(rng.normal(size=6) * 10.0 ** rng.uniform(-10, -1)))
        else:  # near π: the singular branch of log3
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            yield pin.SE3(pin.exp3(axis * (np.pi - 10.0 ** rng.uniform(-12, -2))), rng.normal(size=3))


# relative agreement: a rounding difference in the trace is amplified by acos near π (dθ/dcos → ∞)
@pytest.mark.parametrize(("kind", "tol"), [("general", 1e-10), ("small", 1e-13), ("near_pi", 1e-9)])
def test_log6_and_jlog6_are_pinocchios(kind, tol):
    for M in _poses(kind, 2000):
        R, p = np.ascontiguousarray(M.rotation), np.ascontiguousarray(M.translation)
        out, J = np.empty(6), np.empty((6, 6))
        ik._log6(R, p, out)
        ik._jlog6(R, p, J)
        want, want_J = pin.log6(M).vector, pin.Jlog6(M)
        assert np.abs(out - want).max() <= tol * max(1.0, np.abs(want).max()), (M, out, want)
        assert np.abs(J - want_J).max() <= tol * max(1.0, np.abs(want_J).max()), (M, J, want_J)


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


def test_every_goal_set_solve_agrees_with_pinocchio(ik_calls):
    robot, calls = ik_calls
    outcomes = set()
    for R, p, q0, kw, res in calls:
        problems = solve_problems(res, reference.solve_ik(robot, R, p, q0, **kw))
        assert not problems, problems
        outcomes.add((res.success, res.iterations == kw["max_iterations"]))
    # successes, stalls and attempts cut off by max_iterations all occur
    assert {(True, False), (False, False), (False, True)} <= outcomes


def test_another_frame_agrees_with_pinocchio():
    # the frame argument: a pose of the flange (panda_link8), not of the grasp frame
    robot = load_robot("panda")
    rng = np.random.default_rng(3)
    frame = "panda_link8"
    solved = 0
    for _ in range(20):
        q_goal = rng.uniform(robot.lower, robot.upper)
        R, p = robot.frame_pose(q_goal, frame)
        q0 = np.clip(q_goal + rng.normal(scale=0.3, size=robot.n_dof), robot.lower, robot.upper)
        kw = {"frame": frame, "tol": 1e-6, "max_iterations": 80, "stall_window": 8}
        res = ik.solve_ik(robot, R, p, q0, **kw)
        assert not solve_problems(res, reference.solve_ik(robot, R, p, q0, **kw))
        solved += res.success
    assert solved >= 10  # the poses are reachable from nearby seeds: mostly successes (18 of 20 here)


def test_the_result_is_a_fresh_array(ik_calls):
    # the kernel writes q into a new array: the returned array must be the caller's own, not the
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
