"""A collision checker's robot-side tables are built once per robot and link-pair set and shared by
every checker (harness.world.collision._pair_tables); its scene arrays are the scene's own. Sharing
must not change a verdict, nor let one checker's use leak into another's: the same verdicts and
contacts as a checker built with empty caches, the shared arrays read-only."""

import numpy as np
import pytest

from harness.world import collision
from harness.world.collision import CollisionChecker
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

TABLE = Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1))
SCENES = [
    Scene(TABLE, Cylinder(0.03, 0.2, (0.55, 0.0, 0.3))),
    Scene(TABLE, Cylinder(0.03, 0.2, (0.45, 0.1, 0.3)),
          (Box((0.06, 0.08, 0.25), (0.45, 0.3, 0.325), (0.0, 0.0, 0.3826834, 0.9238795)),
           Cylinder(0.04, 0.3, (0.62, -0.2, 0.35)))),
    Scene(TABLE, Cylinder(0.04, 0.25, (0.5, -0.15, 0.325)), (Box((0.1, 0.1, 0.3), (0.35, -0.05, 0.35)),)),
]


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


def _configurations(robot, n=150):
    rng = np.random.default_rng(7)
    return np.vstack([robot.nominal, rng.uniform(robot.lower, robot.upper, size=(n, robot.n_dof))])


def _answers(checker, Q):
    hand = {link: (np.eye(3), np.array([0.5, 0.0, 0.3])) for link in checker.geometry.links[-3:]}
    return ([checker.in_collision(q) for q in Q], [checker.in_collision(q, allow_target_contact=True) for q in Q],
            [checker.colliding_objects(q) for q in Q[:40]], [checker.self_collisions(q) for q in Q[:40]],
            checker.trajectory_first_contact(Q[:12]), checker.links_colliding_objects(hand),
            checker.links_colliding_objects(hand, allow_target_contact=True))


def test_shared_tables_give_the_verdicts_of_a_fresh_checker(robot):
    Q = _configurations(robot)
    shared = [CollisionChecker(robot, s) for s in SCENES]          # built one after another, sharing
    answers = [_answers(c, Q) for c in shared]
    collision._pair_tables.cache_clear()
    collision._link_group.cache_clear()
    for scene, got in zip(SCENES, answers):
        assert _answers(CollisionChecker(robot, scene), Q) == got
    # the scenes give different answers: the comparison above can fail
    assert len({repr(a[0]) for a in answers}) > 1
    assert shared[0]._si is shared[1]._si                          # shared, not rebuilt


def test_shared_arrays_are_read_only(robot):
    checker = CollisionChecker(robot, SCENES[1])
    arrays = [checker._si, checker._bound_ij, checker._sphere_pair_reach, *checker._k_pairs, *checker._k_sphere_pairs,
              *checker._k_reach, *checker._k_scene, checker._k_bound, checker._k_motion]
    for a in arrays:
        with pytest.raises(ValueError):
            a[...] = 0


def test_custom_self_pairs_get_their_own_tables(robot):
    links = robot.collision_links
    few = CollisionChecker(robot, SCENES[0], self_pairs=[(links[0], links[5]), (links[1], links[6])])
    default = CollisionChecker(robot, SCENES[0])
    assert len(few._pairs) == 2 and len(default._pairs) > 2 and few._si is not default._si


def test_batched_hand_broad_phase_is_the_one_at_a_time_one(robot):
    # goalset.hand_placements asks links_candidates for every yaw and orientation at once: the
    # same candidates as asking placement by placement, and the same contacts as without them
    from harness.world.goalset import _grasp_geometry, grasp_poses, grasp_region_for, yaw_samples

    some = 0
    for scene in SCENES:
        checker = CollisionChecker(robot, scene)
        region = grasp_region_for(scene, 0.0, robot)
        geo = _grasp_geometry(robot, region.frame)
        hands = [geo.link_poses(*poses[flip]) for poses in grasp_poses(region, yaw_samples(16)) for flip in (False, True)]
        batch = checker.links_candidates(hands)
        for lp, near in zip(hands, batch):
            assert np.array_equal(near, checker.links_candidates([lp])[0])
            for allow in (False, True):
                got = checker.links_colliding_objects(lp, allow_target_contact=allow, candidates=near)
                assert got == checker.links_colliding_objects(lp, allow_target_contact=allow)
                some += bool(got)
    assert some and checker.links_candidates([]) == []


def test_stacked_link_poses_are_the_one_at_a_time_ones(robot):
    # hand_placements poses the hand at every yaw and orientation in one stacked product
    from harness.world.goalset import _grasp_geometry, grasp_poses, grasp_region_for, yaw_samples

    region = grasp_region_for(SCENES[1], 0.02, robot)
    geo = _grasp_geometry(robot, region.frame)
    poses = [pose[flip] for pose in grasp_poses(region, yaw_samples(37)) for flip in (False, True)]
    many = geo.link_poses_many(np.array([R for R, _ in poses]), np.array([p for _, p in poses]))
    for (R, p), got in zip(poses, many):
        want = geo.link_poses(R, p)
        assert list(got) == list(want)
        for link in want:
            assert all(np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes()
                       for a, b in zip(got[link], want[link]))


def test_a_yaws_flips_without_the_goal_sets_placements_work_them_out_alike(robot):
    # YawFlips asked alone (admissible_flips) works out its yaw's hand placements itself: the same
    # verdicts and reasons as with those build_goal_set hands it for all yaws at once
    from harness.world.goalset import (
        YawFlips,
        admissible_flips,
        grasp_poses,
        grasp_region_for,
        hand_placements,
        yaw_samples,
    )

    ruled_out = 0
    for scene in SCENES:
        checker = CollisionChecker(robot, scene)
        region = grasp_region_for(scene, 0.0, robot)
        poses = grasp_poses(region, yaw_samples(16))
        for yaw_poses, hands in zip(poses, hand_placements(robot, region, checker, poses)):
            given = YawFlips(robot, region, checker, yaw_poses, hands)
            alone = admissible_flips(robot, region, checker, yaw_poses)
            assert alone == ([f for f in (False, True) if given.admissible(f)], given.reason())
            ruled_out += len(alone[0]) < 2
    assert ruled_out
