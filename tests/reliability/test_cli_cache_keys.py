"""Cache keys through ``harness run`` (issue 10 case 7): the same suite written with every mapping in
another key order (and another YAML style) hits the cache for every run and gives the same
leaderboard; changing one optimizer parameter misses it for every run. The unit-level cases (each
key field, versions, float noise) are in ``tests/experience/test_run_key.py``."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.helpers import leaderboard_results

pytestmark = pytest.mark.slow  # three tiny `harness run`s

BLOCK = """\
name: key-order
robot: panda
task:
  goal_set: {yaw_samples: 4, grasp_height: 0.0}
optimizer:
  plugin: fake_optimizer
  params: {noise: 0.05, n_waypoints: 12}
splits:
  train: {count: 2, seed: 11, clutter: {count: [1, 2], types: [box]}}
  test: {derive_from: train, count: 2, seed: 12}
experiments:
  - {name: main, train: train, test: test}
methods:
  - {learner: random}
  - {learner: oracle}
report: {bootstrap: 20, seed: 3}
"""
# every mapping reversed, block and flow styles swapped, comments added
REORDERED = """\
# the same suite, keys in another order
report: {seed: 3, bootstrap: 20}
methods: [{learner: random}, {learner: oracle}]
experiments:
  - test: test
    train: train
    name: main
splits:
  test: {seed: 12, count: 2, derive_from: train}
  train:
    clutter:
      types: [box]
      count: [1, 2]
    seed: 11
    count: 2
optimizer:
  params:
    n_waypoints: 12
    noise: 0.05
  plugin: fake_optimizer
task: {goal_set: {grasp_height: 0.0, yaw_samples: 4}}
robot: panda
name: key-order
"""


def _run(fake_plugins, tmp_path, name: str, text: str) -> dict:
    suite = tmp_path / f"{name}.yaml"
    suite.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "harness", "run", str(suite), "--out", str(tmp_path / name), "--cache",
         str(tmp_path / "cache"), "--workers", "1"],
        env={**os.environ, **fake_plugins.env}, stdin=subprocess.DEVNULL, capture_output=True, text=True,
        timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr
    return json.loads((tmp_path / name / "leaderboard.json").read_text())


_results = leaderboard_results  # the leaderboard without its timings


def test_key_order_does_not_change_cache_keys_and_a_parameter_does(fake_plugins, tmp_path):
    first = _run(fake_plugins, tmp_path, "block", BLOCK)
    total = first["dataset"]["optimizer_runs"]
    assert total > 0 and first["dataset"]["cached_runs"] == 0
    fake_plugins.reset_calls()

    again = _run(fake_plugins, tmp_path, "reordered", REORDERED)
    assert (again["dataset"]["optimizer_runs"], again["dataset"]["cached_runs"]) == (0, total)
    assert fake_plugins.calls() == 0
    assert _results(again) == _results(first)
    assert (tmp_path / "block" / "runs.csv").read_text() == (tmp_path / "reordered" / "runs.csv").read_text()

    changed = _run(fake_plugins, tmp_path, "changed", BLOCK.replace("noise: 0.05", "noise: 0.06"))
    assert (changed["dataset"]["optimizer_runs"], changed["dataset"]["cached_runs"]) == (total, 0)
    noise = changed["dataset"]["noise_floor_pct"]          # its re-solves run the optimizer too
    assert fake_plugins.calls() == total + noise["n"] + noise["failed"]
