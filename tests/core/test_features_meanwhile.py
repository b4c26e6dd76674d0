"""The features are computed in a driver thread while the experience runs (docs/design.md §2):
the workers are no longer idle while the driver builds the feature table, and the table and what
a failure of it does are what they were."""

from __future__ import annotations

import threading

import pytest

import harness.experience
import harness.features
from harness.errors import BadInputError
from harness.pipeline import run_suite
from harness.store import Store

from tests.helpers import tiny_panda_suite, write_suite

SUITE = tiny_panda_suite("features-meanwhile")


@pytest.fixture
def recorded(monkeypatch):
    """The real experience and feature table, with when and where each ran recorded."""
    events: list[tuple[str, str]] = []
    experience_started = threading.Event()
    real_experience, real_features = harness.experience.build_experience, harness.features.build_feature_table

    def experience(*args, **kwargs):
        experience_started.set()
        events.append(("experience starts", threading.current_thread().name))
        try:
            return real_experience(*args, **kwargs)
        finally:
            events.append(("experience ends", threading.current_thread().name))

    def features(*args, **kwargs):
        # with the stages in sequence this would run after the experience, in the main thread
        assert experience_started.wait(60), "the experience never started"
        events.append(("features start", threading.current_thread().name))
        return real_features(*args, **kwargs)

    monkeypatch.setattr(harness.experience, "build_experience", experience)
    monkeypatch.setattr(harness.features, "build_feature_table", features)
    return events


def test_the_features_are_built_in_another_thread_while_the_experience_runs(recorded, tmp_path):
    suite = write_suite(tmp_path, SUITE)
    result = run_suite(suite, tmp_path / "out", tmp_path / "cache", executor="serial")
    assert result.exit_code == 0
    where = dict((what, thread) for what, thread in recorded)
    assert where["experience starts"] == threading.main_thread().name
    assert where["features start"] != threading.main_thread().name
    # the thread started before the experience was over (the main thread's first run takes longer
    # than the thread's start); the table is the usual one
    assert recorded.index(("features start", where["features start"])) < recorded.index(
        ("experience ends", where["experience starts"]))
    import pandas as pd

    features = pd.read_csv(tmp_path / "out" / "features.csv")
    runs = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert len(features) == len(runs) > 0


def test_a_failing_feature_table_fails_the_run_and_keeps_the_experience(monkeypatch, tmp_path):
    def broken(*args, **kwargs):
        raise BadInputError("situation test/0 has a descriptor of length 3, but ...")

    monkeypatch.setattr(harness.features, "build_feature_table", broken)
    suite = write_suite(tmp_path, SUITE)
    with pytest.raises(BadInputError, match="descriptor of length 3"):
        run_suite(suite, tmp_path / "out", tmp_path / "cache", executor="serial")
    store = Store.open(tmp_path / "cache")
    try:
        assert len(store) > 0  # the finished runs are committed, the next run reuses them
    finally:
        store.close()


def test_leaving_early_waits_for_nothing_and_the_thread_never_holds_up_the_exit():
    import time

    from harness.pipeline import _in_background

    started = threading.Event()

    def slow():
        started.set()
        time.sleep(30)

    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with _in_background(slow):
            assert started.wait(10)
            raise KeyboardInterrupt
    assert time.monotonic() - t0 < 10
    threads = [t for t in threading.enumerate() if t.name == "harness-background"]
    assert threads and all(t.daemon for t in threads)  # the interpreter's exit does not join them
    with _in_background(lambda a, b: a + b, 2, 3) as job:
        assert job.result(10) == 5
