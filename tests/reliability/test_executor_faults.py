"""Process faults injected for real: workers die (os._exit, SIGKILL) or hang; the rest goes on."""

from __future__ import annotations

import pytest

from harness.executors import RunFailure, make_executor

from tests.experience.dask_cluster import needs_dask

DASK = pytest.param("dask", marks=needs_dask)  # skipped, with the reason, without the dask extra

pytestmark = pytest.mark.slow  # spawns worker processes and clusters


def _run(ex, items, timeout_s=60, retries=1):
    import harness_test_fakes as fakes

    return {item["value"]: result for item, result in ex.run(fakes.task, items, timeout_s=timeout_s, retries=retries)}


def _ok(result) -> bool:
    return isinstance(result, dict) and "digest" in result


@pytest.mark.parametrize("kind", ["process", DASK])
@pytest.mark.parametrize("fault", ["exit", "sigkill"])
def test_a_dying_worker_is_retried_then_marked_crashed_and_the_pool_recovers(fake_site, kind, fault):
    items = [{"value": v} for v in range(6)] + [{"value": 99, "fault": fault}]
    with make_executor(kind, workers=2) as ex:
        got = _run(ex, items, retries=1)
        assert isinstance(got[99], RunFailure) and got[99].status == "crashed"
        assert got[99].attempts == 2  # one retry, then given up
        assert all(_ok(got[v]) for v in range(6))
        again = _run(ex, [{"value": v} for v in range(6, 10)])  # the same pool/cluster still works
        assert all(_ok(r) for r in again.values())


@pytest.mark.parametrize("kind", ["process", DASK])
def test_a_worker_dying_once_is_retried_successfully(fake_site, kind, tmp_path, monkeypatch):
    monkeypatch.setenv("HARNESS_FAKE_STATE_DIR", str(tmp_path))
    with make_executor(kind, workers=2) as ex:
        got = _run(ex, [{"value": 1, "fault": "exit_once"}, {"value": 2}], retries=1)
    assert _ok(got[1]) and _ok(got[2])
    assert (tmp_path / "task-1").exists()  # it did die once


def test_no_retries_means_one_attempt(fake_site):
    with make_executor("process", workers=1) as ex:
        got = _run(ex, [{"value": 1, "fault": "exit"}], retries=0)
    assert got[1].status == "crashed" and got[1].attempts == 1


@pytest.mark.parametrize("kind", ["serial", "process", DASK])
def test_a_hanging_run_is_cut_off_by_the_timeout(fake_site, kind):
    items = [{"value": 1, "fault": "hang"}] + [{"value": v} for v in range(2, 6)]
    with make_executor(kind, workers=2) as ex:
        _run(ex, [{"value": 0}])  # warm the workers so start-up is not part of the budget
        got = _run(ex, items, timeout_s=3)
        assert isinstance(got[1], RunFailure) and got[1].status == "timeout"
        assert all(_ok(got[v]) for v in range(2, 6)), got
        assert all(_ok(r) for r in _run(ex, [{"value": 7}, {"value": 8}]).values())
