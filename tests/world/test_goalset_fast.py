"""The fast goal-set construction gives the goal sets of the plain reference (the code before issue
19's speed-ups, tests/world/goalset_reference.py): the same kept yaws, the same reasons for the
dropped ones, the configurations to 1e-9 (the compiled IK rounds differently from pinocchio's:
tests/world/ik_agreement.py). Bit for bit they were until the IK was compiled, which is why
harness.worlds.GOALSET_CACHE_VERSION moved then and only then."""

import numpy as np
import pytest

from harness.suite import load_suite
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.situations import sample_situation
from harness.worlds import _ik_seed
from tests.world import goalset_reference as reference
from tests.world.ik_agreement import goal_set_problems as _same


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


def _situations(robot):
    suite = load_suite("scenarios/fig9_main.yaml")
    # train and test differ in every component (start, target range, clutter count and size)
    return suite.task.goal_set, [sample_situation(split, suite.splits[split], robot, i)
                                 for split in ("train", "test") for i in range(6)]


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


def test_cache_key_pinned(robot):
    # the key moves only with harness.worlds.GOALSET_CACHE_VERSION: version 2 since the compiled IK,
    # whose configurations differ from pinocchio's in their last bits (cached goal sets of version 1
    # would mix the two). A change that alters goal sets bumps the version (and this pin).
    from harness.worlds import _goalset_key

    suite = load_suite("scenarios/fig9_main.yaml")
    s = sample_situation("train", suite.splits["train"], robot, 0)
    assert _goalset_key(s, suite.task.goal_set) == "5a6d1e4ef1da5afe4a14dc9ce261e198c9101306a952ca296e5332ab259d80e6"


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
