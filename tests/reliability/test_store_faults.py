"""Storage faults, injected for real: damaged artifacts and databases are set aside, never loaded."""

from __future__ import annotations

import hashlib
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

from harness.store import STORE_SCHEMA, Store, StoreError, trajectory_npz_bytes
from tests.helpers import key, make_row


@pytest.fixture
def stored(tmp_path):
    store = Store.open(tmp_path)
    store.put(make_row(key(1)), np.ones((8, 7)))
    yield store, tmp_path / store.get(key(1))["artifact"]
    store.close()


def _quarantined(store) -> list[Path]:
    return sorted(p for p in store.quarantine_dir.iterdir())


def test_truncated_artifact_is_quarantined(stored, caplog):
    store, path = stored
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert store.get(key(1)) is None  # reported missing: the run will be recomputed
    assert not path.exists() and len(store) == 0
    names = [p.name for p in _quarantined(store)]
    assert any(n.endswith(".npz") and "checksum-mismatch" in n for n in names)
    assert any(n.endswith(".row.json") for n in names)
    assert key(1)[:12] in caplog.text and "quarantine" in caplog.text


def test_altered_artifact_with_valid_format_is_detected(stored):
    store, path = stored
    path.write_bytes(trajectory_npz_bytes(np.zeros((8, 7))))  # readable, but not what the row vouches for
    assert store.get(key(1)) is None


def test_row_checksum_mismatch_is_detected(stored):
    store, _ = stored
    store._db.execute("UPDATE runs SET checksum = ? WHERE run_key = ?", ("0" * 64, key(1)))
    assert store.get(key(1)) is None and len(store) == 0


def test_deleted_artifact_is_detected(stored):
    store, path = stored
    path.unlink()
    assert store.get(key(1)) is None
    assert any(p.name.endswith(".row.json") and "missing-artifact" in p.name for p in _quarantined(store))


def test_load_trajectory_of_damaged_artifact_names_the_file(stored):
    store, path = stored
    path.write_bytes(b"garbage")
    with pytest.raises(StoreError, match=str(path)):
        store.load_trajectory(key(1))


def test_pickled_artifact_is_never_loaded(tmp_path):
    """An artifact holding a pickled object (matching checksum and all) is refused unexecuted."""
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (marker,))

    with Store.open(tmp_path / "cache") as store:
        store.put(make_row(key(1)), np.ones((4, 7)))
        path = store.directory / store.get(key(1))["artifact"]
        with zipfile.ZipFile(path, "w") as zf, zf.open("trajectory.npy", "w") as f:
            np.lib.format.write_array(f, np.array([Payload()], dtype=object), allow_pickle=True)
        store._db.execute("UPDATE runs SET checksum = ? WHERE run_key = ?",
                          (hashlib.sha256(path.read_bytes()).hexdigest(), key(1)))
        assert store.get(key(1)) is None
        assert any("invalid-artifact" in p.name for p in _quarantined(store))
        store.put(make_row(key(2)), np.ones((4, 7)))
    assert not marker.exists()
    # a stray pickle in the cache directory is simply never opened
    (tmp_path / "cache" / "artifacts" / "evil.pkl").write_bytes(pickle.dumps(Payload()))
    with Store.open(tmp_path / "cache") as store:
        assert store.get(key(2)) is not None
    assert not marker.exists()


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_corrupt_database_is_set_aside_with_a_message_naming_it(tmp_path, caplog, damage):
    with Store.open(tmp_path) as store:
        for i in range(200):
            store.put(make_row(key(i), status="error"), None)
    db = tmp_path / f"runs-v{STORE_SCHEMA}.sqlite"
    (tmp_path / f"{db.name}-wal").unlink(missing_ok=True)
    if damage == "garbage":
        db.write_bytes(b"this is not a database" * 100)
    else:
        data = db.read_bytes()
        db.write_bytes(data[:4096] + b"\0" * 4096 + data[8192 : len(data) // 2])
    store = Store.open(tmp_path)
    try:
        assert str(db) in caplog.text and "corrupt" in caplog.text
        assert len(store) == 0  # a fresh database; the runs will be recomputed
        moved = [p for p in store.quarantine_dir.iterdir() if p.name.endswith(".corrupt")]
        assert len(moved) == 1 and moved[0].stat().st_size > 0  # set aside, not deleted
        store.put(make_row(key(1), status="error"), None)
        assert store.get(key(1)) is not None
    finally:
        store.close()
