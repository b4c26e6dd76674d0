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


def test_summary_json(suite_path):
    result = CliRunner().invoke(inspect_command, [str(suite_path), "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.output)
    assert set(doc) == {"splits"} and set(doc["splits"]) == {"train", "test"}
    for name, n in (("train", 2), ("test", 1)):
        s = doc["splits"][name]
        assert s["situations"] == n
        g = s["goals_per_situation"]
        assert set(g) == {"mean", "min", "max"} and 0 <= g["min"] <= g["mean"] <= g["max"] <= 8
        assert all(isinstance(v, int) and v > 0 for v in s["dropped"].values())
    table = CliRunner().invoke(inspect_command, [str(suite_path)])
    assert table.exit_code == 0 and "train" in table.output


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
