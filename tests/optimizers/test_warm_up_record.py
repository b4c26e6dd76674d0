"""A driver skips the background kernel warm-up when numba's cache still holds every kernel the
last one compiled (harness/warmup_record.py), and runs it whenever that is in doubt."""

from __future__ import annotations

import pickle

import pytest
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp

from harness.api import optimizer_warm_up_numba_only
from harness.warmup import KernelWarmUp, _factory, _records, warm_up_parts
from harness.warmup_record import cache_serves

ORIGIN = "goalset-harness:harness_plugins.optimizers.goalset_chomp"


def _record_paths():
    factory = _factory("goalset_chomp", ORIGIN)
    return factory, _records(factory, "goalset_chomp", "panda", warm_up_parts(factory))


@pytest.fixture
def warmed():
    """A finished warm-up (its processes run once, from no record): the records it wrote."""
    factory, paths = _record_paths()
    for path in paths:
        path.unlink(missing_ok=True)
    warm = KernelWarmUp("goalset_chomp", ORIGIN, "panda").start()
    assert warm._procs and not warm.skipped  # no record: the warm-up runs
    warm.wait()
    assert all(path.exists() for path in paths)
    return factory, paths


def test_the_built_in_warm_up_is_numba_only_and_records_what_it_compiled(warmed):
    factory, paths = warmed
    assert optimizer_warm_up_numba_only(factory)
    for path in paths:
        names = {(module, name) for module, name, _ in pickle.loads(path.read_bytes())["functions"]}
        assert names  # the kernels it holds, e.g. the descent in one part, the check in the other
    every = {(m, n) for p in paths for m, n, _ in pickle.loads(p.read_bytes())["functions"]}
    assert ("harness_plugins.optimizers.covariant_numba", "descend") in every
    assert ("harness.world.cull", "self_segments") in every


def test_a_second_driver_starts_no_warm_up_while_the_cache_serves_it(warmed):
    warm = KernelWarmUp("goalset_chomp", ORIGIN, "panda").start()
    assert warm.skipped and not warm._procs
    warm.before_runs([], store=set(), fresh=True)  # nothing to wait for


def test_a_stale_kernel_or_a_changed_warm_up_runs_it_again(warmed, monkeypatch, tmp_path):
    factory, paths = warmed
    # a kernel whose source stamp changed (an edit of it or of a helper it compiles in)
    from harness_plugins.optimizers import covariant_numba

    cache_file = covariant_numba.descend._cache._cache_file
    monkeypatch.setattr(cache_file, "_source_stamp", ("edited", ()))
    assert not all(cache_serves(path, factory) for path in paths)
    warm = KernelWarmUp("goalset_chomp", ORIGIN, "panda").start()
    try:
        assert warm._procs and not warm.skipped
    finally:
        warm.stop()
    monkeypatch.undo()
    assert all(cache_serves(path, factory) for path in paths)
    # a record of another warm-up source, an empty record, no record, garbage: not vouched for
    record = pickle.loads(paths[0].read_bytes())
    for name, value in [("other", {**record, "optimizer_source": "0" * 64}), ("empty", {**record, "functions": []})]:
        (tmp_path / name).write_bytes(pickle.dumps(value))
        assert not cache_serves(tmp_path / name, factory)
    (tmp_path / "garbage").write_bytes(b"not a pickle")
    assert not cache_serves(tmp_path / "garbage", factory)
    assert not cache_serves(tmp_path / "missing", factory)


def test_an_optimizer_without_the_declaration_always_warms_up():
    class Mine(GoalSetChomp):
        warm_up_numba_only = False

    assert not optimizer_warm_up_numba_only(Mine)
    assert _records(Mine, "mine", "panda", [[None]]) is None
