"""build_experience with the real world model, store and executors and the fake optimizer."""

from __future__ import annotations

import io
import json
import random

import numpy as np
import pandas as pd
import pytest
import workload

from harness.executors import make_executor
from harness.experience import build_experience, execute_run, make_spec, optimizer_identity
from harness.store import RUN_COLUMNS, Store

from tests.experience.dask_cluster import needs_dask

OUTCOME = ["run_key", "situation_id", "yaw_index", "goal_q", "cost", "cost_prior", "cost_obstacle", "status",
           "iterations", "collision_free", "checksum", "error"]


def _build(specs, cache, kind="serial", workers=None, **kw):
    with Store.open(cache) as store, make_executor(kind, workers=workers) as ex:
        return build_experience(specs, store, ex, progress=False, **kw)


def test_table_has_one_row_per_spec_in_order_and_the_rerun_is_all_cached(fake_plugins, tmp_path):
    specs = workload.specs(fake_plugins.plugins, n_situations=2, n_goals=4)
    table, summary = _build(specs, tmp_path)
    assert list(table.columns) == list(RUN_COLUMNS)
    assert list(table["run_key"]) == [s.key for s in specs]
    assert set(table["status"]) == {"converged"} and table["cost"].notna().all()
    assert (summary.optimizer_runs, summary.cached_runs, summary.failures) == (8, 0, {})
    assert fake_plugins.calls() == 8
    assert table["init"].eq("straight_line").all() and table["optimizer_version"].eq("1").all()
    first_goal = json.loads(table["goal_q"].iloc[0])
    assert len(first_goal) == 7

    again, summary2 = _build(specs, tmp_path)
    assert (summary2.optimizer_runs, summary2.cached_runs) == (0, 8)
    assert fake_plugins.calls() == 8  # nothing recomputed
    pd.testing.assert_frame_equal(again, table)

    _, summary3 = _build(specs, tmp_path, fresh=True)
    assert (summary3.optimizer_runs, summary3.cached_runs) == (8, 0) and fake_plugins.calls() == 16


@pytest.mark.parametrize("kind,workers", [("process", 1), ("process", 2), pytest.param("dask", 2, marks=needs_dask)])
def test_serial_process_and_dask_give_bit_identical_tables_in_any_order(fake_plugins, tmp_path, kind, workers):
    specs = workload.specs(fake_plugins.plugins, n_situations=3, n_goals=4, noise=0.05)
    reference, _ = _build(specs, tmp_path / "serial")
    shuffled = specs[:]
    random.Random(workers).shuffle(shuffled)
    table, summary = _build(shuffled, tmp_path / f"{kind}{workers}", kind, workers)
    assert summary.optimizer_runs == len(specs)
    table = table.set_index("run_key").loc[reference["run_key"]].reset_index()
    # costs, final goals and the artifacts' bytes (checksums) agree exactly
    pd.testing.assert_frame_equal(table[OUTCOME], reference[OUTCOME], check_exact=True)
    with Store.open(tmp_path / "serial") as a, Store.open(tmp_path / f"{kind}{workers}") as b:
        for key in reference["run_key"]:
            assert np.array_equal(a.load_trajectory(key), b.load_trajectory(key))


def test_randomness_comes_from_the_run_key(fake_plugins):
    spec = workload.specs(fake_plugins.plugins, n_situations=1, n_goals=2, noise=0.05)
    np.random.seed(123)
    a = execute_run(spec[0])
    np.random.seed(456)  # global state is irrelevant...
    b = execute_run(spec[0])
    assert a.row["cost"] == b.row["cost"] and np.array_equal(a.trajectory, b.trajectory)
    assert execute_run(spec[1]).row["cost"] != a.row["cost"]  # ...the key is what matters
    np.random.seed(7)
    before = np.random.random()
    np.random.seed(7)
    execute_run(spec[0])
    assert np.random.random() == before  # and the caller's global state is left as it was


def test_an_optimizer_that_raises_or_returns_nan_marks_those_runs_and_the_rest_go_on(fake_plugins, tmp_path):
    import harness_test_fakes as fakes

    for fault, status in (("raise", "error"), ("nan", "diverged")):
        specs = workload.specs(fake_plugins.plugins, n_situations=3, n_goals=4, fault=fault, fault_fraction=0.4)
        bad = [fakes.selected(s.goal_q, 0.4) for s in specs]
        assert 0 < sum(bad) < len(specs)
        table, summary = _build(specs, tmp_path / fault)
        assert list(table["status"]) == [status if b else "converged" for b in bad]
        assert summary.failures == {status: sum(bad)}
        failed = table[table["status"] == status]
        assert not failed["collision_free"].any()
        if fault == "raise":
            assert failed["error"].str.contains("RuntimeError: injected fault").all()
            assert failed["error"].str.contains("Traceback").all()
            assert failed["artifact"].eq("").all()
        else:
            assert failed["cost"].isna().all()
        # deterministic failures are cached like any result
        calls = fake_plugins.calls()
        _, again = _build(specs, tmp_path / fault)
        assert again.cached_runs == len(specs) and fake_plugins.calls() == calls


def test_the_same_situation_in_two_splits_is_run_once_with_each_identity(fake_plugins, tmp_path):
    train = workload.specs(fake_plugins.plugins, n_situations=1, n_goals=3, split="train")
    test = workload.specs(fake_plugins.plugins, n_situations=1, n_goals=3, split="test")
    assert [s.key for s in train] == [s.key for s in test]  # geometry, not names, is the key
    table, summary = _build(train + test, tmp_path)
    assert summary.optimizer_runs == 3 and fake_plugins.calls() == 3
    assert list(table["split"]) == ["train"] * 3 + ["test"] * 3
    assert list(table["situation_id"]) == ["train/0"] * 3 + ["test/0"] * 3


def test_an_initial_trajectory_is_part_of_the_key(fake_plugins, tmp_path):
    plugins = fake_plugins.plugins
    [situation] = workload.situations(1)
    goal = workload.goals(situation, 1)[0]
    plain = make_spec(situation, goal, 0.0, workload.FAKE, {}, plugins)
    init = np.linspace(np.asarray(situation.start), goal.q, 9)
    seeded = make_spec(situation, goal, 0.0, workload.FAKE, {}, plugins, init=init)
    assert plain.key != seeded.key
    assert seeded.key == make_spec(situation, goal, 0.0, workload.FAKE, {}, plugins, init=init.copy()).key
    table, _ = _build([plain, seeded], tmp_path)
    assert table["init"].iloc[0] == "straight_line" and table["init"].iloc[1].startswith("trajectory:")


def test_a_spec_made_with_the_optimizer_identity_is_the_spec_made_without(fake_plugins):
    # the driver computes the identity once per suite instead of once per run (issue 19)
    plugins = fake_plugins.plugins
    [situation] = workload.situations(1)
    goal = workload.goals(situation, 1)[0]
    params = {"n_waypoints": 9}
    identity = optimizer_identity(plugins, workload.FAKE, params)
    assert identity.params != params  # defaults included: a changed default changes the key
    given = make_spec(situation, goal, 0.0, workload.FAKE, params, plugins, identity=identity)
    assert vars(given) == vars(make_spec(situation, goal, 0.0, workload.FAKE, params, plugins))
    with pytest.raises(ValueError, match="identity"):  # another optimizer's or other parameters' identity
        make_spec(situation, goal, 0.0, workload.FAKE, {"n_waypoints": 10}, plugins, identity=identity)


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_plain_lines_without_a_terminal_and_a_bar_on_one(fake_plugins, tmp_path, monkeypatch):
    from harness import progress

    specs = workload.specs(fake_plugins.plugins, n_situations=1, n_goals=4)
    for stream in (io.StringIO(), _Tty()):
        monkeypatch.setattr(progress.sys, "stderr", stream)
        with Store.open(tmp_path / type(stream).__name__) as store, make_executor("serial") as ex:
            build_experience(specs[:2], store, ex)
            build_experience(specs, store, ex)
        text = stream.getvalue()
        assert "experience: 4 runs (2 computed, 2 cached), failures: none" in text
        if isinstance(stream, _Tty):
            assert "cache hits 2" in text and "runs/s" in text
        else:
            assert "\r" not in text and "\x1b[" not in text  # no redrawing without a terminal


def test_nothing_to_compute_starts_no_worker(fake_plugins, tmp_path):
    specs = workload.specs(fake_plugins.plugins, n_situations=1, n_goals=3)
    _build(specs, tmp_path)
    with Store.open(tmp_path) as store, make_executor("process", workers=2) as ex:
        _, summary = build_experience(specs, store, ex, progress=False)
        assert summary.cached_runs == 3 and not ex._pool  # all cached: no process was spawned
        empty, nothing = build_experience([], store, ex, progress=False)
        assert list(empty.columns) == list(RUN_COLUMNS) and empty.empty
        assert (nothing.optimizer_runs, nothing.cached_runs) == (0, 0) and not ex._pool
