"""The dask executor against a real scheduler address (issue 19 item 6): a scheduler and two
worker processes started here on 127.0.0.1, ``harness run --executor dask --scheduler ADDR``
gives the serial run's results, the runs execute in the workers and the store stays with the
driver."""

from __future__ import annotations

import os
import subprocess
import sys

import pandas as pd

from tests.experience.dask_cluster import local_scheduler, needs_dask

pytestmark = needs_dask  # every test here needs a dask cluster

SUITE = """\
name: dask-cluster
robot: panda
task: {goal_set: {yaw_samples: 8}}
optimizer: {plugin: fake_optimizer, params: {noise: 0.05}}
splits:
  train: {count: 4, seed: 7}
  test: {count: 2, seed: 8}
experiments: [{name: main, train: train, test: test}]
methods: [{learner: random}, {learner: oracle}]
report: {figures: false}
"""
OUTCOME = ["run_key", "cost", "status", "goal_q", "checksum", "collision_free"]


def _run(suite, out, cache, env, *extra):
    proc = subprocess.run([sys.executable, "-m", "harness", "run", str(suite), "--out", str(out),
                           "--cache", str(cache), *extra], env={**os.environ, **env},
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return pd.read_csv(out / "runs.csv").sort_values("run_key").reset_index(drop=True)


def test_a_scheduler_address_runs_the_experience_on_its_workers(fake_plugins, tmp_path):
    suite = tmp_path / "suite.yaml"
    suite.write_text(SUITE)
    serial = _run(suite, tmp_path / "serial", tmp_path / "c-serial", fake_plugins.env, "--executor", "serial")
    fake_plugins.reset_calls()
    with local_scheduler(2, env=fake_plugins.env) as address:
        runs = _run(suite, tmp_path / "dask", tmp_path / "c-dask", fake_plugins.env,
                    "--executor", "dask", "--scheduler", address)
    pd.testing.assert_frame_equal(runs[OUTCOME], serial[OUTCOME], check_exact=True)
    pids = {line.split()[0] for line in fake_plugins.call_log.read_text().splitlines()}
    assert len(runs) and 1 <= len(pids) <= 2  # solved in the cluster's worker processes
    # the workers never saw the cache: the driver wrote every row and artifact
    stored = {p.stem for p in (tmp_path / "c-dask" / "artifacts").rglob("*.npz")}
    assert set(runs["run_key"]) <= stored


def test_the_executor_counts_the_cluster_s_worker_threads(fake_site):
    from harness.executors import make_executor

    import harness_test_fakes as fakes

    with local_scheduler(2) as address, make_executor("dask", scheduler=address) as ex:
        assert ex.workers == 2
        got = {item["value"]: r for item, r in ex.run(fakes.task, [{"value": v} for v in range(8)], timeout_s=60)}
    assert sorted(got) == list(range(8))
    assert {r["threads"] for r in got.values()} == {"1"}
