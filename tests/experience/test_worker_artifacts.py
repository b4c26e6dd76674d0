"""Workers write the trajectory artifacts, the driver verifies and commits (docs/design.md §7;
issue 19 item 3): the same bytes as the driver would write, never a file replaced by a worker,
a row only after its worker reported the file durable, the driver's own write as the fallback."""

from __future__ import annotations

import os
import time

import numpy as np
import workload

import harness.store as store_module
from harness.executors import make_executor
from harness.experience import StoredRun, build_experience, execute_run
from harness.store import ArtifactWriter, Store, artifact_relpath, trajectory_npz_bytes


def _settled(directory: str, key: str, timeout: float = 30.0) -> bool:
    """Whether this process's writer put ``key``'s artifact durably at its final name."""
    writer, deadline = ArtifactWriter.for_process(), time.monotonic() + timeout
    while True:
        got = dict(writer.settled(directory))
        if key in got:
            return got[key]
        assert time.monotonic() < deadline, "the writer never settled the artifact"
        time.sleep(0.01)


def test_a_worker_written_artifact_holds_the_bytes_the_driver_would_write(fake_plugins, tmp_path):
    spec = workload.specs(fake_plugins.plugins, n_situations=1, n_goals=1)[0]
    directory = os.path.abspath(tmp_path)
    outcome = StoredRun(directory)(spec)
    assert outcome.trajectory is None and outcome.artifact.staged  # no arrays travel back
    reference = execute_run(spec)
    expected = trajectory_npz_bytes(reference.trajectory, reference.cost_history)
    assert outcome.artifact.data == expected
    assert _settled(directory, spec.key)
    assert (tmp_path / artifact_relpath(spec.key)).read_bytes() == expected
    with Store.open(tmp_path) as store:
        row = store.commit(outcome.row, None, artifact=outcome.artifact, durable=True)
        assert row["checksum"] == outcome.artifact.checksum
        np.testing.assert_array_equal(store.load_trajectory(spec.key), reference.trajectory)
    assert not list(tmp_path.rglob("*.tmp"))


def test_the_driver_rewrites_a_reported_artifact_that_does_not_verify(fake_plugins, tmp_path):
    spec = workload.specs(fake_plugins.plugins, n_situations=1, n_goals=1)[0]
    directory = os.path.abspath(tmp_path)
    outcome = StoredRun(directory)(spec)
    assert _settled(directory, spec.key)
    final = tmp_path / artifact_relpath(spec.key)
    final.write_bytes(b"not the trajectory")  # something else wrote to the cache meanwhile
    with Store.open(tmp_path) as store:
        store.commit(outcome.row, None, artifact=outcome.artifact, durable=True)
        assert final.read_bytes() == outcome.artifact.data
        assert store.get(spec.key) is not None and not store.quarantined


def test_a_worker_never_replaces_an_existing_file(fake_plugins, tmp_path):
    spec = workload.specs(fake_plugins.plugins, n_situations=1, n_goals=1)[0]
    final = tmp_path / artifact_relpath(spec.key)
    final.parent.mkdir(parents=True)
    final.write_bytes(b"a file another row may vouch for")
    outcome = StoredRun(os.path.abspath(tmp_path))(spec)
    assert not outcome.artifact.staged  # the name was taken: left to the driver
    assert final.read_bytes() == b"a file another row may vouch for"
    with Store.open(tmp_path) as store:  # the driver writes it under the write lock
        store.commit(outcome.row, None, artifact=outcome.artifact)
        assert final.read_bytes() == outcome.artifact.data and store.get(spec.key) is not None
    assert not list(tmp_path.rglob("*.tmp"))


def test_process_workers_write_the_artifacts_and_every_committed_row_verifies(fake_plugins, tmp_path, monkeypatch):
    specs = workload.specs(fake_plugins.plugins, n_situations=4, n_goals=6, delay_s=0.05)
    written_by_driver = []
    real = store_module._write_atomic
    monkeypatch.setattr(store_module, "_write_atomic", lambda *a: written_by_driver.append(a[0]) or real(*a))
    with Store.open(tmp_path / "workers") as store, make_executor("process", workers=2) as ex:
        table, summary = build_experience(specs, store, ex, progress=False)
        assert summary.optimizer_runs == len(specs) and len(store) == len(specs)
        for spec in specs:
            assert store.get(spec.key) is not None
    # the driver writes only what no later result of the same worker reported durable
    assert len(written_by_driver) < len(specs) // 2, written_by_driver
    assert not list((tmp_path / "workers").rglob("*.tmp"))
    with Store.open(tmp_path / "serial") as store, make_executor("serial") as ex:
        reference, _ = build_experience(specs, store, ex, progress=False)
    assert list(table["checksum"]) == list(reference["checksum"])  # the same bytes either way


class _NeverReports:
    """An executor whose workers share the driver's files but never report an artifact durable
    (a slow disk, a stuck fsync thread): each run's outcome arrives with an empty ``settled``."""

    kind, workers, default_window, reads_driver_files = "fake", 1, 4, True

    def __init__(self, store: Store):
        self.store, self.committed_before_next = store, []

    def run(self, fn, items, window=None, timeout_s=None, retries=0, warm_up=None):
        import dataclasses

        for spec in items:
            self.committed_before_next.append(len(self.store))
            yield spec, dataclasses.replace(fn(spec), settled=())


def test_a_run_whose_report_never_comes_is_committed_within_the_wait_bound(fake_plugins, tmp_path, monkeypatch):
    """Rows must not pile up waiting for reports: past DURABLE_WAIT_S (here 0) the driver writes
    the file itself, so by the next result every earlier run is committed."""
    import harness.experience as experience_module

    monkeypatch.setattr(experience_module, "DURABLE_WAIT_S", 0.0)
    specs = workload.specs(fake_plugins.plugins, n_situations=2, n_goals=4)
    with Store.open(tmp_path) as store:
        ex = _NeverReports(store)
        build_experience(specs, store, ex, progress=False)
        assert ex.committed_before_next == list(range(len(specs)))
        assert len(store) == len(specs)
        for spec in specs:
            assert store.get(spec.key) is not None  # each verifies against its checksum
