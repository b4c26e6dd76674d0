"""Determinism through ``harness run``: serial, process and dask executors, any worker count, give
identical run tables and leaderboards (the fake optimizer draws noise from the run's seed)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

from tests.experience.dask_cluster import needs_dask

pytestmark = pytest.mark.slow

SUITE = """\
name: determinism
robot: panda
task: {goal_set: {yaw_samples: 8}}
optimizer: {plugin: fake_optimizer, params: {noise: 0.05}}
splits:
  train: {count: 4, seed: 7}
  test: {count: 2, seed: 8}
experiments: [{name: main, train: train, test: test}]
methods: [{learner: random}, {learner: linear_regression}, {learner: oracle}]
"""
OUTCOME = ["run_key", "situation_id", "yaw_index", "cost", "cost_prior", "cost_obstacle", "status", "goal_q",
           "checksum", "collision_free"]


def _run_all(fake_plugins, tmp_path, executors) -> dict:
    suite = tmp_path / "suite.yaml"
    suite.write_text(SUITE)
    results = {}
    for kind, workers in executors:
        out = tmp_path / f"{kind}{workers}"
        proc = subprocess.run(
            [sys.executable, "-m", "harness", "run", str(suite), "--out", str(out), "--cache", str(tmp_path / f"c-{out.name}"),
             "--executor", kind, "--workers", str(workers)],
            env={**os.environ, **fake_plugins.env}, capture_output=True, text=True, timeout=600, check=False)
        assert proc.returncode == 0, proc.stderr
        board = json.loads((out / "leaderboard.json").read_text())
        rows = [[{k: v for k, v in r.items() if not k.endswith(("_s", "_ms"))} for r in e["rows"]]
                for e in board["experiments"]]
        runs = pd.read_csv(out / "runs.csv").sort_values("run_key").reset_index(drop=True)[OUTCOME]
        results[out.name] = (rows, runs)
    return results


def _assert_same(results: dict) -> None:
    ref_rows, ref_runs = results.pop("serial1")
    for name, (rows, runs) in results.items():
        assert rows == ref_rows, name
        pd.testing.assert_frame_equal(runs, ref_runs, check_exact=True)


def test_every_executor_and_worker_count_gives_the_same_leaderboard(fake_plugins, tmp_path):
    _assert_same(_run_all(fake_plugins, tmp_path, (("serial", 1), ("process", 1), ("process", 2))))


def test_the_dask_executor_gives_the_serial_leaderboard(fake_plugins, tmp_path):
    _assert_same(_run_all(fake_plugins, tmp_path, (("serial", 1), ("dask", 2))))


for _mark in needs_dask:  # skipped, with the reason, without the dask extra
    test_the_dask_executor_gives_the_serial_leaderboard = _mark(test_the_dask_executor_gives_the_serial_leaderboard)
