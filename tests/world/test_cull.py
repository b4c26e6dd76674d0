"""The compiled broad phase of the python-fcl judge (harness/world/cull.py) against the numpy one it
replaced (harness/world/collision_reference.py): the same poses, candidates and cleared segments."""

import numpy as np
import pytest

from harness.world.collision import CollisionChecker
from harness.world.collision_reference import ReferenceCollisionChecker
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

SCENE = Scene(Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1)), Cylinder(0.03, 0.2, (0.45, 0.0, 0.3)),
              (Box((0.06, 0.08, 0.25), (0.47, 0.14, 0.325)), Cylinder(0.04, 0.3, (0.55, -0.15, 0.35))))


@pytest.fixture(scope="module")
def checkers():
    robot = load_robot("panda")
    return robot, CollisionChecker(robot, SCENE), ReferenceCollisionChecker(robot, SCENE)


def test_frames_match_the_numpy_poses(checkers):
    robot, fast, _ = checkers
    Q = np.random.default_rng(0).uniform(robot.lower, robot.upper, size=(50, robot.n_dof))
    g = fast.geometry
    R, P, X = g.frames(Q)
    R_ref, P_ref = g.poses(Q)
    np.testing.assert_allclose(R, R_ref, atol=1e-12)
    np.testing.assert_allclose(P, P_ref, atol=1e-12)
    np.testing.assert_allclose(X, g.sphere_centers(R_ref, P_ref), atol=1e-12)


@pytest.mark.parametrize("include_target", [True, False])
def test_broad_phase_candidates_match(checkers, include_target):
    """Same (primitive, link) and link-pair candidates on 600 configurations, near the table and
    the bottle as well as anywhere in the joint limits, with allowed contact on a random half."""
    robot, fast, ref = checkers
    rng = np.random.default_rng(3)
    Q = np.vstack([rng.uniform(robot.lower, robot.upper, size=(300, robot.n_dof)),
                   robot.clip(robot.nominal + rng.normal(0, 0.5, size=(300, robot.n_dof)))])
    allow = rng.random(len(Q)) < 0.5
    _, _, scene_f, self_f = fast._broad(Q, include_target, True, allow)
    _, _, scene_r, self_r = ref._broad(Q, include_target, True, allow)
    assert np.array_equal(scene_f, scene_r) and np.array_equal(self_f, self_r)
    assert 0.05 < scene_f.any(axis=(0, 2)).mean() < 0.95 and self_f.any()   # both outcomes occur


@pytest.mark.parametrize("approach_fraction", [0.2, None])
def test_scene_culling_clears_the_same_segments(checkers, approach_fraction):
    """Without self-collision the compiled segment test is the numpy one, shortcuts included."""
    robot, fast, ref = checkers
    rng = np.random.default_rng(5)
    for _ in range(40):
        start = robot.clip(robot.nominal + rng.uniform(-0.4, 0.4, robot.n_dof))
        goal = robot.clip(start + rng.uniform(-1.0, 1.0, robot.n_dof))
        traj = np.linspace(start, goal, 24)
        for include_target in (True, False):
            got = fast._uncleared_rows(traj, 0.02, include_target, False, approach_fraction)
            want = ref._uncleared_rows(traj, 0.02, include_target, False, approach_fraction)
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_hull_distance_runs_never_clear_a_touching_segment(checkers):
    """CollisionChecker._hull_cleared: a segment it clears for a link pair has no densified row at
    which python-fcl finds that pair in contact (random wrist-heavy trajectories, every pair the
    spheres leave doubtful)."""
    from harness.world import cull
    from harness.world.collision import _collide, densify

    robot, fast, _ = checkers
    g = fast.geometry
    rng = np.random.default_rng(11)
    cleared_total = touching_total = 0
    for _ in range(60):
        start = robot.clip(robot.nominal + rng.uniform(-0.5, 0.5, robot.n_dof))
        goal = robot.clip(start + np.r_[rng.uniform(-0.3, 0.3, 4), rng.uniform(-2.5, 2.5, 3)])
        traj = np.ascontiguousarray(np.linspace(start, goal, 12))
        R, P, X = g.frames(traj)
        dq = np.abs(np.diff(traj, axis=0))
        wanted = np.ones(len(traj) - 1, dtype=bool)
        ok = np.empty((len(traj) - 1, len(fast._pairs)), dtype=bool)
        moves = np.zeros(ok.shape)
        a, b, ball_local, ball_radius = fast._k_pairs
        ball_reach, sphere_reach, pair_joints, hull_reach = fast._k_reach
        cull.self_segments(R, P, X, dq, wanted, a, b, ball_local, ball_radius, ball_reach, *fast._k_sphere_pairs,
                           sphere_reach, pair_joints, hull_reach, g._k_link_start, ok, moves)
        for n in np.nonzero(~ok.all(axis=0))[0]:
            todo = ~ok[:, n]
            out = fast._hull_cleared(n, R, P, todo, moves[:, n])
            i, j = fast._pairs[n]
            for t in np.nonzero(todo)[0]:
                rows = densify(traj[t:t + 2], 0.02)
                Rd, Pd, _ = g.frames(rows)
                touch = False
                for r in range(len(rows)):
                    g.place(Rd[r], Pd[r], (i, j))
                    touch |= _collide(g.objects[i], g.objects[j])
                assert not (out[t] and touch), f"pair {g.links[i]}/{g.links[j]} segment {t}"
                cleared_total += bool(out[t])
                touching_total += touch
    assert cleared_total > 50 and touching_total > 0   # the sample clears segments and holds contacts
