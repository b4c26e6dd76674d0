"""The same faults through the real ``harness run`` command (fake optimizer, everything else real)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from harness.store import STORE_SCHEMA, Store
from tests.helpers import ctrl_c_as_in_a_terminal, leaderboard_results

pytestmark = pytest.mark.slow

SUITE = """\
name: fake-cli
robot: panda
task: {goal_set: {yaw_samples: 8}}
optimizer: {plugin: fake_optimizer, params: {delay_s: %(delay)s}}
splits:
  train: {count: 4, seed: 101}
  test: {count: 2, seed: 303}
experiments: [{name: main, train: train, test: test}]
methods: [{learner: random}, {learner: oracle}]
"""


def _suite(tmp_path: Path, delay: float = 0.15) -> Path:
    path = tmp_path / "suite.yaml"
    path.write_text(SUITE % {"delay": delay})
    return path


def _harness(env: dict, *args, **popen) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "harness", "run", *map(str, args)], env={**os.environ, **env},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def _rows(cache: Path) -> int:
    import sqlite3

    try:
        con = sqlite3.connect(cache / f"runs-v{STORE_SCHEMA}.sqlite", timeout=30)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


def _wait_rows(cache: Path, n: int, proc: subprocess.Popen, timeout: float = 300) -> None:
    deadline = time.monotonic() + timeout
    while _rows(cache) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["sigint", "sigkill"])
def test_interrupted_harness_run_then_the_same_command_recomputes_only_what_is_missing(fake_plugins, tmp_path, sig):
    suite, cache, out = _suite(tmp_path), tmp_path / "cache", tmp_path / "out"
    args = (suite, "--out", out, "--cache", cache, "--workers", "2")
    proc = _harness(fake_plugins.env, *args, start_new_session=True, preexec_fn=ctrl_c_as_in_a_terminal)
    _wait_rows(cache, 4, proc)
    os.killpg(proc.pid, sig)  # Ctrl-C reaches the whole process group; SIGKILL only the driver's group
    _, err = proc.communicate(timeout=60)
    if sig == signal.SIGINT:
        assert proc.returncode == 130, err
        assert "interrupted" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    committed = _rows(cache)
    fake_plugins.reset_calls()

    proc = _harness(fake_plugins.env, *args)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    runs = pd.read_csv(out / "runs.csv")
    dataset = json.loads((out / "leaderboard.json").read_text())["dataset"]
    # the interrupted run never reached the noise floor's re-solves: this one computes them too
    noise = dataset["noise_floor_pct"]["n"] + dataset["noise_floor_pct"]["failed"]
    assert fake_plugins.calls() == len(runs) - committed + noise
    assert (dataset["optimizer_runs"], dataset["cached_runs"]) == (len(runs) - committed, committed)
    with Store.open(cache) as store:
        assert set(runs["run_key"]) <= set(store.keys()) and len(store) == len(runs) + noise
        for key in runs["run_key"]:
            store.load_trajectory(key)


_results = leaderboard_results  # the leaderboard without its timings (fit_s, choose_ms)


def test_two_harness_runs_on_one_cache_at_once(fake_plugins, tmp_path):
    suite, cache = _suite(tmp_path, delay=0.02), tmp_path / "cache"
    procs = [_harness(fake_plugins.env, suite, "--out", tmp_path / f"out{i}", "--cache", cache, "--workers", "1")
             for i in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    a, b = (pd.read_csv(tmp_path / f"out{i}" / "runs.csv") for i in range(2))
    pd.testing.assert_frame_equal(a, b)
    boards = [json.loads((tmp_path / f"out{i}" / "leaderboard.json").read_text()) for i in range(2)]
    assert _results(boards[0]) == _results(boards[1])
    noise = boards[0]["dataset"]["noise_floor_pct"]
    with Store.open(cache) as store:  # every key stored once: the runs and the noise floor's re-solves
        assert set(a["run_key"]) <= set(store.keys())
        assert len(store) == len(a) + noise["n"] + noise["failed"]
