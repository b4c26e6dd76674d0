"""The six minimal features (paper §3.1.1) on hand-built scenes with the real Panda."""

import importlib.metadata

import numpy as np
import pytest
from tests.features.feature_world import BOTTLE, FAR_TABLE, TABLE, hand_goal_set, make_context

from harness.errors import BadInputError
from harness.plugins import PluginManager
from harness.world.collision import CollisionChecker
from harness.world.goalset import build_goal_set
from harness.world.potential import obstacle_potential
from harness.world.scene import Box, Cylinder, Scene
from harness_plugins.features import minimal
from harness_plugins.features.minimal import MinimalFeatures

COLUMNS = ("start_goal_distance", "goal_obstacle_cost", "straight_line_obstacle_cost", "goal_radius",
           "elbow_room", "target_collision")


@pytest.fixture(scope="module")
def open_scene():
    return Scene(TABLE, BOTTLE, ())


@pytest.fixture(scope="module")
def open_goals(panda, open_scene):
    return build_goal_set(panda, open_scene, panda.nominal, n_yaw=16)


def _goal(goal_set, yaw_index):
    return next(g for g in goal_set.goals if g.yaw_index == yaw_index)


def test_registered_as_minimal_with_the_six_columns():
    entry = [ep for ep in importlib.metadata.entry_points(group="harness") if ep.name == "minimal_features"]
    assert [ep.value for ep in entry] == ["harness_plugins.features.minimal"]
    manager = PluginManager()
    manager.register_module(minimal, name="minimal_features")
    features = manager.create("features", "minimal", clearance=0.1)
    assert isinstance(features, MinimalFeatures)
    assert features.columns == COLUMNS
    assert features.get_params()["clearance"] == 0.1


def test_one_finite_value_per_goal(panda, open_scene, open_goals):
    assert len(open_goals.goals) >= 12  # the hand-built bottle is reachable from almost every side
    out = MinimalFeatures().compute(make_context(panda, open_scene, open_goals))
    assert set(out) == set(COLUMNS)
    for col in COLUMNS:
        assert out[col].shape == (len(open_goals.goals),)
        assert np.isfinite(out[col]).all()
    assert (out["target_collision"] >= 0).all() and (out["target_collision"] <= 1).all()


def test_start_goal_distance_is_the_configuration_space_norm(panda, open_scene, open_goals):
    start = panda.nominal + 0.1
    out = MinimalFeatures().compute(make_context(panda, open_scene, open_goals, start=start))
    expected = [np.linalg.norm(g.q - start) for g in open_goals.goals]
    np.testing.assert_allclose(out["start_goal_distance"], expected, rtol=1e-12)


def test_obstacle_costs_match_the_sphere_potential(panda, open_scene, open_goals):
    """Σ_b c(sdf(x_b) − r_b) at the goal and summed along the line (pinocchio, Scene.signed_distance),
    the target a field of its own weighted by the allowed-contact rule (harness/world/contact.py):
    the hand and fingers pay nothing for it at the goal."""
    eps = 0.1
    T = 16
    context = make_context(panda, open_scene, open_goals, n_waypoints=T)
    out = MinimalFeatures(clearance=eps).compute(context)
    target_only = Scene(FAR_TABLE, open_scene.target, ())
    allowed = np.array([link in panda.allowed_target_contact for link in panda.sphere_link])
    for g, line in enumerate(context.straight_lines):
        per_waypoint = []
        for t, q in enumerate(line):
            x, r = panda.sphere_centers(q), panda.sphere_radius
            weight = np.where(allowed, np.clip((1 - t / (T - 1)) / 0.2, 0, 1), 1.0)
            c = (obstacle_potential(open_scene.signed_distance(x, include_target=False) - r, eps)
                 + weight * obstacle_potential(target_only.signed_distance(x, include_target=True) - r, eps))
            per_waypoint.append(c.sum())
        hand_at_goal = obstacle_potential(target_only.signed_distance(panda.sphere_centers(line[-1])) - r, eps)
        assert hand_at_goal[allowed].sum() > 0, "the goal's hand must be near the bottle for this test"
        assert out["goal_obstacle_cost"][g] == pytest.approx(per_waypoint[-1], rel=1e-10, abs=1e-14)
        assert out["straight_line_obstacle_cost"][g] == pytest.approx(sum(per_waypoint), rel=1e-10, abs=1e-14)


def test_costs_vanish_far_from_everything_and_exclude_the_target_on_request(panda):
    # nothing within reach: every sphere clearance exceeds eps
    empty = Scene(FAR_TABLE, Cylinder(radius=0.03, height=0.2, position=(3.0, 0.0, 0.3)), ())
    goals = hand_goal_set(panda, empty, [panda.nominal, panda.nominal + 0.3])
    out = MinimalFeatures().compute(make_context(panda, empty, goals))
    np.testing.assert_array_equal(out["goal_obstacle_cost"], 0.0)
    np.testing.assert_array_equal(out["straight_line_obstacle_cost"], 0.0)
    np.testing.assert_array_equal(out["target_collision"], 0.0)
    # a target swallowing the hand costs only while it counts as an obstacle
    hand = panda.sphere_centers(panda.nominal)[panda.sphere_link.index("panda_hand")]
    swallowed = Scene(FAR_TABLE, Cylinder(radius=0.2, height=0.4, position=tuple(hand)), ())
    with_target = MinimalFeatures().compute(make_context(panda, swallowed, goals))
    without = MinimalFeatures(include_target=False).compute(make_context(panda, swallowed, goals))
    assert with_target["goal_obstacle_cost"][0] > 1.0
    np.testing.assert_array_equal(without["goal_obstacle_cost"], 0.0)
    assert without["target_collision"][0] == 1.0  # the target is still what target_collision looks at


def test_goal_far_from_clutter_has_larger_goal_radius_than_one_beside_a_box(panda):
    box = Box(size=(0.06, 0.06, 0.3), position=(0.45, 0.13, 0.35))
    scene = Scene(TABLE, BOTTLE, (box,))
    goal_set = build_goal_set(panda, scene, panda.nominal, n_yaw=16)
    blocked = sorted(k for k, why in goal_set.dropped.items() if why == "collision:obstacle_0")
    assert blocked, goal_set.dropped  # the box takes out the yaws whose hand would sit in it
    radius = dict(zip([g.yaw_index for g in goal_set.goals],
                      MinimalFeatures().compute(make_context(panda, scene, goal_set))["goal_radius"]))
    beside = blocked[0] - 1  # the free sample next to the first blocked one
    assert goal_set.free[beside] and radius[beside] == 0
    far = (blocked[len(blocked) // 2] + goal_set.n_yaw // 2) % goal_set.n_yaw  # opposite the box
    assert goal_set.free[far] and radius[far] >= 2
    assert radius[far] > radius[beside]


def test_goal_radius_reads_the_free_mask_with_wrap_around(panda, open_scene, open_goals):
    free = np.array([True, True, True, False, True, True, True, True])
    # any real configurations will do: goal_radius reads only the yaw indices and the mask
    configs = [_goal(open_goals, k).q for k in (1, 2, 3, 5, 8)]
    goals = hand_goal_set(panda, open_scene, configs, yaw_index=[0, 1, 2, 4, 7], n_yaw=8, free=free)
    out = MinimalFeatures().compute(make_context(panda, open_scene, goals))
    # 0: left wraps to 7, 6, 5, 4 (4 free) right 1, 2 -> 2;  7: right wraps to 0, 1, 2 -> 3, left 6, 5, 4 -> 3
    np.testing.assert_array_equal(out["goal_radius"], [2, 1, 0, 0, 3])


def test_goal_beside_a_box_has_less_elbow_room(panda, open_scene, open_goals):
    near, far = _goal(open_goals, 12), _goal(open_goals, 4)
    elbow_near = panda.sphere_centers(near.q)[panda.elbow_sphere]
    elbow_far = panda.sphere_centers(far.q)[panda.elbow_sphere]
    gap = 0.09  # box face this far above the elbow centre (nothing else of the arm is up there)
    box = Box(size=(0.1, 0.1, 0.1), position=tuple(elbow_near + [0.0, 0.0, gap + 0.05]))
    scene = Scene(TABLE, BOTTLE, (box,))
    assert not CollisionChecker(panda, scene).in_collision(near.q)  # still a valid goal
    goals = hand_goal_set(panda, scene, [near.q, far.q], yaw_index=[12, 4], n_yaw=16)
    room = MinimalFeatures().compute(make_context(panda, scene, goals))["elbow_room"]
    assert room[0] == pytest.approx(gap, abs=1e-12)  # the SDF at the elbow centre: the box face
    assert room[1] == pytest.approx(open_scene.signed_distance(elbow_far[None])[0], abs=1e-12)
    assert room[1] > room[0]


def _tail_spheres(panda, context, goal, m):
    return np.stack([panda.sphere_centers(q) for q in context.straight_lines[goal, -m:]])


def test_straight_line_through_the_target_has_target_collision(panda, open_goals):
    m, T = 8, 16  # the hand moves about 4 cm between waypoints
    probe = Scene(FAR_TABLE, BOTTLE, ())
    goal = _goal(open_goals, 4)
    goals = hand_goal_set(panda, probe, [goal.q])
    context = make_context(panda, probe, goals, n_waypoints=T)
    # put a small bottle on the hand's path, six waypoints before the goal
    hand = panda.sphere_link.index("panda_hand")
    on_path = panda.sphere_centers(context.straight_lines[0, T - 6])[hand]
    through = Scene(FAR_TABLE, Cylinder(radius=0.015, height=0.04, position=tuple(on_path)), ())
    ctx = make_context(panda, through, goals, n_waypoints=T)
    value = MinimalFeatures(target_collision_window=m).compute(ctx)["target_collision"][0]
    assert value > 0
    # the same fraction from pinocchio and the scene SDF (the far table plays no part)
    clear = through.signed_distance(_tail_spheres(panda, ctx, 0, m).reshape(-1, 3)).reshape(m, -1)
    assert value == pytest.approx(np.mean((clear - panda.sphere_radius < 0).any(axis=1)))
    # the goal itself is clear of it: a window of one sees nothing
    assert MinimalFeatures(target_collision_window=1).compute(ctx)["target_collision"][0] == 0.0
    # a tolerance deeper than any penetration forgives it
    lenient = MinimalFeatures(target_collision_window=m, target_tolerance=1.0)
    assert lenient.compute(ctx)["target_collision"][0] == 0.0


def test_straight_line_avoiding_the_target_has_none(panda, open_goals):
    aside = Scene(FAR_TABLE, Cylinder(radius=0.03, height=0.2, position=(0.45, -0.7, 0.3)), ())
    goals = hand_goal_set(panda, aside, [g.q for g in open_goals.goals])
    ctx = make_context(panda, aside, goals)
    out = MinimalFeatures(target_collision_window=64).compute(ctx)
    np.testing.assert_array_equal(out["target_collision"], 0.0)


def test_real_goals_do_not_collide_with_the_target_they_grasp(panda, open_scene, open_goals):
    # the window of one is the goal configuration: fcl found it collision-free, the spheres agree
    out = MinimalFeatures(target_collision_window=1).compute(make_context(panda, open_scene, open_goals))
    np.testing.assert_array_equal(out["target_collision"], 0.0)


@pytest.mark.parametrize("params", [{"clearance": 0.0}, {"target_collision_window": 0},
                                    {"target_collision_window": 2.5}, {"target_tolerance": -0.01}])
def test_bad_parameters_are_refused(panda, open_scene, open_goals, params):
    with pytest.raises(BadInputError, match="minimal features"):
        MinimalFeatures(**params).compute(make_context(panda, open_scene, open_goals))
