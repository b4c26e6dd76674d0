"""The fast goal-set construction gives exactly the goal sets of the plain reference (the code before
issue 19's speed-ups, tests/world/goalset_reference.py): the same kept yaws, the same reasons for the
dropped ones, bit-identical configurations. That is why the goal-set cache key did not change."""

import numpy as np
import pytest

from harness.suite import load_suite
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.situations import sample_situation
from harness.worlds import _ik_seed
from tests.world import goalset_reference as reference


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


def _situations(robot):
    suite = load_suite("scenarios/fig9_main.yaml")
    # train and test differ in every component (start, target range, clutter count and size)
    return suite.task.goal_set, [sample_situation(split, suite.splits[split], robot, i)
                                 for split in ("train", "test") for i in range(6)]


def _same(a, b) -> list[str]:
    problems = []
    if a.dropped != b.dropped:
        problems.append(f"dropped {a.dropped} != {b.dropped}")
    if [g.yaw_index for g in a.goals] != [g.yaw_index for g in b.goals]:
        problems.append("kept yaws differ")
    elif not all(np.array_equal(g.q, h.q) for g, h in zip(a.goals, b.goals)):
        problems.append("configurations differ")
    if not np.array_equal(a.free, b.free):
        problems.append("free differs")
    return problems


def test_same_goal_sets_as_reference(robot):
    spec, situations = _situations(robot)
    kept = 0
    for s in situations:
        kw = {"n_yaw": spec.yaw_samples, "grasp_height": spec.grasp_height, "ik_restarts": spec.ik_restarts,
              "seed": _ik_seed(s)}
        fast = build_goal_set(robot, s.scene(), np.asarray(s.start), **kw)
        ref = reference.build_goal_set(robot, s.scene(), np.asarray(s.start), **kw)
        assert not _same(fast, ref), f"{s.situation_id}: {_same(fast, ref)}"
        kept += len(fast.goals)
    # the situations exercise both kept and dropped yaws
    assert 0 < kept < spec.yaw_samples * len(situations)


def test_same_reasons_with_few_restarts(robot):
    # ik_restarts=2: no random seeds; the reasons come from the first pass alone
    _, situations = _situations(robot)
    for s in situations[:4] + situations[6:8]:
        kw = {"n_yaw": 8, "grasp_height": 0.02, "ik_restarts": 2, "seed": _ik_seed(s)}
        fast = build_goal_set(robot, s.scene(), np.asarray(s.start), **kw)
        ref = reference.build_goal_set(robot, s.scene(), np.asarray(s.start), **kw)
        assert not _same(fast, ref), f"{s.situation_id}: {_same(fast, ref)}"


def test_cache_key_unchanged(robot):
    # the goal sets are bit for bit those of c91956e (above), so the goal-set cache entries written
    # then stay valid and the key must not move: fig9_main train/0's key is the one it had then. A
    # change that alters goal sets bumps harness.worlds.GOALSET_CACHE_VERSION (and this pin).
    from harness.worlds import _goalset_key

    suite = load_suite("scenarios/fig9_main.yaml")
    s = sample_situation("train", suite.splits["train"], robot, 0)
    assert _goalset_key(s, suite.task.goal_set) == "ec67679626602d3f6b9ca012b6f862c48c06e4383e3f51f9c4fcdf983f614f12"


def test_grasp_poses_are_the_region_poses():
    # computed for all yaws at once, bit for bit (signed zeros too) what GraspRegion.pose gives
    from harness.world.goalset import GraspRegion, grasp_poses, yaw_samples

    region = GraspRegion(np.array([0.45, -0.1, 0.3]), "panda_grasp")
    for n_yaw in (1, 3, 16, 37):
        poses = grasp_poses(region, yaw_samples(n_yaw))
        for k, yaw in enumerate(yaw_samples(n_yaw)):
            for flip in (False, True):
                (R, p), (R2, p2) = region.pose(float(yaw), flip), poses[k][flip]
                assert np.array_equal(R, R2) and np.array_equal(np.signbit(R), np.signbit(R2))
                assert np.array_equal(p, p2)
