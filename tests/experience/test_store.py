"""Store: rows and artifacts round-trip, first writer wins, transient failures are not stored."""

from __future__ import annotations

import hashlib
import math
import sqlite3

import numpy as np
import pytest

from harness.store import (
    STORE_SCHEMA,
    Store,
    StoreError,
    default_cache_dir,
    trajectory_npz_bytes,
)
from tests.helpers import key, make_row


def test_row_and_trajectory_round_trip(tmp_path):
    traj = np.random.default_rng(0).standard_normal((16, 7))
    with Store.open(tmp_path) as store:
        store.put(make_row(key(1)), traj)
        row = store.get(key(1))
        assert row["status"] == "converged" and row["yaw_index"] == 3 and row["collision_free"] is True
        assert row["artifact"] == f"artifacts/{key(1)[:2]}/{key(1)}.npz"
        assert row["checksum"] == hashlib.sha256((tmp_path / row["artifact"]).read_bytes()).hexdigest()
        np.testing.assert_array_equal(store.load_trajectory(key(1)), traj)
        assert store.get(key(2)) is None and len(store) == 1
    # the database is in WAL mode, at the schema's file name
    con = sqlite3.connect(tmp_path / f"runs-v{STORE_SCHEMA}.sqlite")
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_nan_cost_survives_sqlite(tmp_path):
    with Store.open(tmp_path) as store:
        store.put(make_row(key(1), status="diverged", cost=math.nan), None)
        row = store.get(key(1))
    assert row["status"] == "diverged" and math.isnan(row["cost"]) and row["artifact"] == ""


def test_first_writer_wins_and_each_key_is_stored_once(tmp_path):
    a, b = Store.open(tmp_path), Store.open(tmp_path)
    a.put(make_row(key(1), cost=1.5), np.zeros((4, 2)))
    kept = b.commit(make_row(key(1), cost=9.0), np.ones((4, 2)))
    assert kept["cost"] == 1.5
    np.testing.assert_array_equal(b.load_trajectory(key(1)), np.zeros((4, 2)))
    replaced = b.commit(make_row(key(1), cost=9.0), np.ones((4, 2)), replace=True)
    assert replaced["cost"] == 9.0 and a.get(key(1))["cost"] == 9.0
    assert len(a) == 1
    a.close(), b.close()


def test_crashed_and_timeout_rows_are_not_stored(tmp_path):
    with Store.open(tmp_path) as store:
        for i, status in enumerate(("crashed", "timeout")):
            store.put(make_row(key(i), status=status), None)
        assert len(store) == 0


def test_artifact_bytes_do_not_depend_on_time():
    traj = np.arange(14.0).reshape(7, 2)
    assert trajectory_npz_bytes(traj) == trajectory_npz_bytes(traj.copy())


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("HARNESS_CACHE", str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("HARNESS_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "goalset-harness"


def test_load_trajectory_of_unknown_run_names_the_store(tmp_path):
    with Store.open(tmp_path) as store, pytest.raises(StoreError, match="not in the store"):
        store.load_trajectory(key(5))
