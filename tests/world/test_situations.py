"""Situation sampling: deterministic, serialisable, and clear errors for impossible splits."""

import json

import numpy as np
import pytest

from harness.errors import SceneError
from harness.suite import SplitSpec
from harness.world.collision import CollisionChecker
from harness.world.robot import load_robot
from harness.world.situations import Situation, sample_situation, sample_situations
from harness.worlds import goal_set_for


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


@pytest.fixture(scope="module")
def situations(robot):
    return sample_situations("train", SplitSpec(count=6, seed=11), robot)


def test_reproducible_and_prefix_stable(robot, situations):
    again = sample_situations("train", SplitSpec(count=6, seed=11), robot)
    assert [s.key() for s in again] == [s.key() for s in situations]
    more = sample_situations("train", SplitSpec(count=8, seed=11), robot)
    assert [s.key() for s in more[:6]] == [s.key() for s in situations]  # counts can grow
    other = sample_situations("train", SplitSpec(count=6, seed=12), robot)
    assert not {s.key() for s in other} & {s.key() for s in situations}


def test_geometry_follows_the_split(robot, situations):
    spec = SplitSpec(count=6, seed=11)
    top = spec.table.position[2] + spec.table.size[2] / 2
    for s in situations:
        assert s.situation_id == f"train/{s.index}" and s.robot == "panda"
        x, y, z = s.target.position
        assert spec.target.x[0] <= x <= spec.target.x[1] and spec.target.y[0] <= y <= spec.target.y[1]
        assert z == pytest.approx(top + spec.target.height / 2)
        assert spec.clutter.count[0] <= len(s.obstacles) <= spec.clutter.count[1]
        for o in s.obstacles:
            d = np.hypot(o.position[0] - x, o.position[1] - y)
            assert spec.clutter.distance[0] <= d <= spec.clutter.distance[1]
            height = o.size[2] if hasattr(o, "size") else o.height
            assert o.position[2] - height / 2 == pytest.approx(top)
        start = np.array(s.start)
        assert np.all(np.abs(start - robot.nominal) <= spec.start.perturbation + 1e-12)
        assert not CollisionChecker(robot, s.scene()).in_collision(start)


def test_canonical_json_round_trip(situations):
    for s in situations:
        d = json.loads(json.dumps(s.to_dict()))
        back = Situation.from_dict(d)
        assert back == s
        assert back.key() == s.key() and back.canonical_json() == s.canonical_json()
        doc = json.loads(s.canonical_json())
        assert "split" not in doc and "index" not in doc
        assert set(doc) == {"robot", "start", "target", "table", "obstacles"}
        assert set(d["target"]) == {"position", "orientation", "radius", "height"}
        assert d["table"]["type"] == "box" and len(d["start"]) == 7
    renamed = Situation.from_dict({**situations[0].to_dict(), "split": "test", "index": 99})
    assert renamed.key() == situations[0].key()


def test_a_kept_key_is_the_hash_of_the_geometry_and_only_of_it(situations):
    """Situation.key() is computed once per instance; what it keeps never goes stale or leaks."""
    import dataclasses
    import hashlib
    import pickle

    s = Situation.from_dict(situations[1].to_dict())
    fresh = Situation.from_dict(situations[1].to_dict())
    want = hashlib.sha256(s.canonical_json().encode()).hexdigest()
    assert s.key() == want and s.key() == want  # the kept value is the hash, the second time too
    assert s == fresh and hash(s) == hash(fresh) and repr(s) == repr(fresh)  # not a field
    assert pickle.loads(pickle.dumps(s)).key() == want
    moved = dataclasses.replace(s, start=tuple(x + 0.01 for x in s.start))
    assert moved.key() == hashlib.sha256(moved.canonical_json().encode()).hexdigest() != want


def test_descriptor_fixed_length(situations):
    lengths = {len(s.descriptor()) for s in situations}
    assert lengths == {7 + 3 + 8}
    assert np.all(np.isfinite(np.stack([s.descriptor() for s in situations])))


def test_goal_set_of_an_uncluttered_situation(robot):
    s = sample_situation("open", SplitSpec(count=1, seed=3, clutter={"count": (0, 0)}), robot, 0)
    gs = goal_set_for(s, robot)
    assert gs.n_yaw == 16 and len(gs.goals) >= 8
    assert np.allclose(gs.region.center, s.target.position)


@pytest.mark.parametrize("override, words", [
    ({"target": {"x": (0.9, 1.4)}}, "off the table"),
    ({"target": {"y": (0.5, 0.7)}}, "off the table"),
    ({"clutter": {"count": (12, 12), "distance": (0.1, 0.12), "min_clearance": 0.05}}, "could not place"),
    ({"start": {"nominal": [0.0] * 5}}, "start.nominal"),
])
def test_bad_split_names_the_split(robot, override, words):
    spec = SplitSpec(count=3, seed=1, **override)
    with pytest.raises(SceneError, match=words) as err:
        sample_situations("my_split", spec, robot)
    assert "'my_split'" in str(err.value)


def test_negative_count_and_empty_range(robot):
    bad = SplitSpec.model_construct(**{**SplitSpec(count=1, seed=0).__dict__, "count": -1})
    with pytest.raises(SceneError, match="'neg'.*negative"):
        sample_situations("neg", bad, robot)
    base = SplitSpec(count=1, seed=0)
    tgt = base.target.model_construct(**{**base.target.__dict__, "x": (0.6, 0.5)})
    bad = SplitSpec.model_construct(**{**base.__dict__, "target": tgt})
    with pytest.raises(SceneError, match="'empty'.*empty"):
        sample_situations("empty", bad, robot)


def test_every_goal_dropped_names_split(robot):
    # a wall of clutter right around the bottle leaves no way in
    spec = SplitSpec(count=1, seed=5, clutter={"count": (7, 7), "types": ["cylinder"], "distance": (0.1, 0.1),
                                               "size": (0.04, 0.04), "height": (0.3, 0.35), "min_clearance": 0.0})
    s = sample_situation("walled", spec, robot, 0)
    with pytest.raises(SceneError, match="'walled'.*every one of the 16 goals"):
        goal_set_for(s, robot)


def test_clutter_that_blocks_a_fixed_start_is_drawn_again():
    """With ``perturbation: 0`` the start is the nominal configuration; clutter standing in the arm
    is drawn again (seed 8000's third situation blocked it on the first draw) instead of failing."""
    from harness.suite import SplitSpec
    from harness.world.collision import CollisionChecker
    from harness.world.robot import load_robot
    from harness.world.situations import sample_situation

    robot = load_robot("panda")
    spec = SplitSpec(count=4, seed=8000, start={"perturbation": 0.0}, target={"x": [0.46, 0.46], "y": [0.0, 0.0]},
                     clutter={"count": [2, 3], "distance": [0.1, 0.28]})
    for i in range(4):
        s = sample_situation("family", spec, robot, i)
        assert np.allclose(s.start, robot.nominal)
        assert not CollisionChecker(robot, s.scene()).in_collision(np.asarray(s.start))
        assert s == sample_situation("family", spec, robot, i)     # still deterministic
