"""`harness inspect`: the per-split summary and the one-situation dump (issue 3, item 5)."""

import json

import pytest
from click.testing import CliRunner

from harness.inspect import inspect_command, inspect_suite
from harness.suite import load_suite

SUITE = """
name: tiny
task: {goal_set: {yaw_samples: 8, ik_restarts: 3}}
splits:
  train: {count: 2, seed: 1, clutter: {count: [0, 0]}}
  test: {count: 1, seed: 2, clutter: {count: [1, 1], distance: [0.3, 0.4]}}
experiments: [{name: main, train: train, test: test}]
methods: [{learner: random}]
"""


@pytest.fixture(scope="module")
def suite_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("inspect") / "tiny.yaml"
    path.write_text(SUITE)
    return path


def test_summary_json(suite_path, tmp_path):
    result = CliRunner().invoke(inspect_command, [str(suite_path), "--json", "--cache", str(tmp_path)])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert set(doc) == {"splits"} and set(doc["splits"]) == {"train", "test"}
    for name, n in (("train", 2), ("test", 1)):
        s = doc["splits"][name]
        assert s["situations"] == n
        g = s["goals_per_situation"]
        assert set(g) == {"mean", "min", "max"} and 0 <= g["min"] <= g["mean"] <= g["max"] <= 8
        assert all(isinstance(v, int) and v > 0 for v in s["dropped"].values())
        # the shares are per-situation fractions of the 8 yaw samples, averaged
        assert s["yaw_samples"] == 8 and s["kept_share"] == pytest.approx(g["mean"] / 8)
        unreachable = s["dropped"].get("unreachable", 0) / (8 * n)
        assert s["reachable_share"] == pytest.approx(1 - unreachable)
        assert s["dropped_share"].keys() == s["dropped"].keys()
        assert s["kept_share"] + sum(s["dropped_share"].values()) == pytest.approx(1.0)
    # the goal sets went to the cache named on the command line, and are read back from it
    cached = sorted((tmp_path / "goalsets").glob("*.json"))
    assert len(cached) >= 3
    table = CliRunner().invoke(inspect_command, [str(suite_path), "--cache", str(tmp_path)])
    assert table.exit_code == 0 and "train" in table.output and "reachable %" in table.output
    assert sorted((tmp_path / "goalsets").glob("*.json")) == cached


def test_reachable_share_counts_only_unreachable_samples():
    """On hand-made goal sets: only samples dropped as unreachable lower the reachable share."""
    from harness.inspect import _split_summary
    from harness.worlds import World

    class GoalSet:
        def __init__(self, kept, dropped):
            self.goals = [None] * kept
            self.dropped = dict(enumerate(dropped, start=kept))

    worlds = [World(None, None, GoalSet(2, ["unreachable", "collision:obstacle_0"])),
              World(None, None, GoalSet(4, []), redraws=1)]
    s = _split_summary(worlds, 4)
    assert s["kept_share"] == pytest.approx((2 / 4 + 4 / 4) / 2)
    assert s["reachable_share"] == pytest.approx(1 - (1 / 4) / 2)
    assert s["dropped_share"] == {"collision:obstacle_0": pytest.approx(0.125), "unreachable": pytest.approx(0.125)}
    assert s["redrawn"] == 1


def test_situation_dump(suite_path):
    doc = inspect_suite(load_suite(suite_path), split="test", situation=0)
    assert doc["robot"] == "panda" and len(doc["start"]) == 7
    assert set(doc["target"]) == {"position", "orientation", "radius", "height"}
    assert doc["table"]["type"] == "box" and len(doc["table"]["size"]) == 3
    (obstacle,) = doc["obstacles"]
    assert obstacle["type"] in {"box", "cylinder"} and len(obstacle["orientation"]) == 4
    assert doc["goals"] and all(set(g) == {"yaw_index", "yaw", "q"} and len(g["q"]) == 7 for g in doc["goals"])
    result = CliRunner().invoke(inspect_command, [str(suite_path), "--split", "test", "--situation", "0", "--json"])
    assert result.exit_code == 0 and json.loads(result.output) == json.loads(json.dumps(doc))


def test_bad_situation_arguments(suite_path):
    suite = load_suite(suite_path)
    with pytest.raises(Exception, match="no split 'nope'"):
        inspect_suite(suite, split="nope", situation=0)
    with pytest.raises(Exception, match="0..0"):
        inspect_suite(suite, split="test", situation=5)
