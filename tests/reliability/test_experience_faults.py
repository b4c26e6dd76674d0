"""Experience faults injected for real: killed and interrupted drivers, concurrent drivers, crashed
workers and damaged artifacts. Each case counts the optimizer calls that actually happened."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import workload

from harness.executors import make_executor
from harness.experience import build_experience
from harness.store import STORE_SCHEMA, Store
from tests.helpers import ctrl_c_as_in_a_terminal

DRIVER = Path(__file__).resolve().parents[1] / "fakes" / "drive_experience.py"
N_SIT, N_GOALS = 4, 8
N = N_SIT * N_GOALS


def _driver(cache: Path, out: Path, env: dict, *extra: str, **popen) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(DRIVER), str(cache), str(out), "--situations", str(N_SIT), "--goals", str(N_GOALS),
         *extra], env={**os.environ, **env}, stderr=subprocess.PIPE, text=True, **popen)


def _rows(cache: Path) -> int:
    db = cache / f"runs-v{STORE_SCHEMA}.sqlite"
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(db, timeout=30)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:  # not created yet
        return 0


def _wait_for_rows(cache: Path, at_least: int, proc: subprocess.Popen, timeout: float = 120) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        n = _rows(cache)
        if n >= at_least:
            return n
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    raise AssertionError(f"fewer than {at_least} rows after {timeout} s")


def _verify_store(cache: Path, expected_keys: set[str]) -> None:
    with Store.open(cache) as store:
        keys = store.keys()
        assert len(keys) == len(set(keys))
        assert set(keys) == expected_keys
        for k in keys:  # every committed row is complete: its artifact verifies
            assert store.get(k) is not None
            store.load_trajectory(k)
        assert not store.quarantined


def _children(pid: int) -> list[int]:
    try:
        out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True, check=False).stdout
    except FileNotFoundError:
        return []
    return [int(x) for x in out.split()]


@pytest.mark.slow
def test_sigkill_of_the_driver_then_the_same_command_recomputes_only_what_is_missing(fake_plugins, tmp_path):
    cache, out = tmp_path / "cache", tmp_path / "runs.csv"
    proc = _driver(cache, out, fake_plugins.env, "--delay", "0.2")
    _wait_for_rows(cache, 6, proc)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    committed = _rows(cache)
    calls_before = fake_plugins.calls()
    assert 6 <= committed < N
    # the killed driver's workers die with it (no orphans still computing)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.1)
    assert not [w for w in workers if Path(f"/proc/{w}/status").exists()
                and "zombie" not in Path(f"/proc/{w}/status").read_text()]
    assert calls_before - committed <= 2 * 2  # only runs in flight (window of 2 workers) were lost

    fake_plugins.reset_calls()
    proc = _driver(cache, out, fake_plugins.env, "--delay", "0.2")  # the same command
    assert proc.wait(300) == 0, proc.stderr.read()
    assert fake_plugins.calls() == N - committed  # exactly the missing runs, no duplicates
    assert f"computed={N - committed} cached={committed}" in proc.stderr.read()
    table = pd.read_csv(out)
    assert len(table) == N and table["status"].eq("converged").all()
    _verify_store(cache, set(table["run_key"]))


@pytest.mark.slow
def test_sigint_commits_what_finished_and_exits_130(fake_plugins, tmp_path):
    cache, out = tmp_path / "cache", tmp_path / "runs.csv"
    # a new session, and SIGINT to the whole group: what Ctrl-C in a terminal does
    proc = _driver(cache, out, fake_plugins.env, "--delay", "0.2", start_new_session=True,
                   preexec_fn=ctrl_c_as_in_a_terminal)
    _wait_for_rows(cache, 4, proc)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(60) == 130
    assert "interrupted after" in proc.stderr.read()
    committed = _rows(cache)
    assert 4 <= committed < N
    with Store.open(cache) as store:
        keys = set(store.keys())
    _verify_store(cache, keys)
    fake_plugins.reset_calls()
    proc = _driver(cache, out, fake_plugins.env, "--delay", "0.2")
    assert proc.wait(300) == 0, proc.stderr.read()
    assert fake_plugins.calls() == N - committed


@pytest.mark.slow
def test_two_drivers_on_one_cache_both_finish_with_the_same_results(fake_plugins, tmp_path):
    cache = tmp_path / "cache"
    procs = [_driver(cache, tmp_path / f"runs{i}.csv", fake_plugins.env, "--delay", "0.02", "--workers", "1")
             for i in range(2)]
    for p in procs:
        assert p.wait(300) == 0, p.stderr.read()
    a, b = (pd.read_csv(tmp_path / f"runs{i}.csv") for i in range(2))
    pd.testing.assert_frame_equal(a, b)  # identical, wall_s included: both hold the first-stored rows
    assert len(a) == N
    _verify_store(cache, set(a["run_key"]))
    # each run computed at least once and at most once per driver (a run the other driver has
    # committed before submission is reused, but two drivers in lockstep may both compute it)
    assert N <= fake_plugins.calls() <= 2 * N


@pytest.mark.slow
def test_crashed_runs_are_marked_not_cached_and_retried_next_time(fake_plugins, tmp_path):
    import harness_test_fakes as fakes

    specs = workload.specs(fake_plugins.plugins, n_situations=2, n_goals=4, fault="exit", fault_fraction=0.3)
    bad = {s.key for s in specs if fakes.selected(s.goal_q, 0.3)}
    assert 0 < len(bad) < len(specs)
    with Store.open(tmp_path) as store, make_executor("process", workers=2) as ex:
        table, summary = build_experience(specs, store, ex, progress=False, retries=1)
        crashed = table[table["status"] == "crashed"]
        assert set(crashed["run_key"]) == bad and summary.failures == {"crashed": len(bad)}
        assert crashed["error"].str.contains("exited with code 17").all()
        assert fake_plugins.calls() == len(specs) + len(bad)  # each crashing run tried twice
        assert len(store) == len(specs) - len(bad)
        _, again = build_experience(specs, store, ex, progress=False, retries=0)
        assert (again.cached_runs, again.optimizer_runs) == (len(specs) - len(bad), len(bad))


@pytest.mark.slow
def test_a_hanging_optimizer_is_cut_off_and_the_rest_finish(fake_plugins, tmp_path):
    import harness_test_fakes as fakes

    specs = workload.specs(fake_plugins.plugins, n_situations=2, n_goals=4, fault="hang", fault_fraction=0.3)
    bad = {s.key for s in specs if fakes.selected(s.goal_q, 0.3)}
    assert 0 < len(bad) < len(specs)
    with Store.open(tmp_path) as store, make_executor("process", workers=2) as ex:
        table, summary = build_experience(specs, store, ex, progress=False, timeout_s=3)
    assert set(table.loc[table["status"] == "timeout", "run_key"]) == bad
    assert table.loc[~table["run_key"].isin(bad), "status"].eq("converged").all()
    assert summary.failures == {"timeout": len(bad)}


def test_damaged_artifacts_are_recomputed_and_only_those(fake_plugins, tmp_path):
    specs = workload.specs(fake_plugins.plugins, n_situations=2, n_goals=4)
    with Store.open(tmp_path) as store, make_executor("serial") as ex:
        table, _ = build_experience(specs, store, ex, progress=False)
        paths = [tmp_path / a for a in table["artifact"]]
        paths[0].write_bytes(paths[0].read_bytes()[:100])       # truncated
        paths[1].unlink()                                        # deleted
        store._db.execute("UPDATE runs SET checksum = 'x' WHERE run_key = ?", (specs[2].key,))  # row mismatch
        calls = fake_plugins.calls()
        again, summary = build_experience(specs, store, ex, progress=False)
    assert (summary.optimizer_runs, summary.cached_runs) == (3, len(specs) - 3)
    assert fake_plugins.calls() == calls + 3 and len(summary.quarantined) == 3
    pd.testing.assert_frame_equal(again.drop(columns="wall_s"), table.drop(columns="wall_s"))
