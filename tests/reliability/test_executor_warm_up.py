"""The executor receives its warm-up explicitly (issue 17 item 5): ``run(..., warm_up=hook)`` calls
``hook(item)`` once per worker process before its first item; a function attribute is not a protocol."""

from __future__ import annotations

import pytest

from harness.executors import make_executor

from tests.experience.dask_cluster import needs_dask


@pytest.mark.parametrize("kind, workers", [("serial", 1), ("process", 2), pytest.param("dask", 2, marks=needs_dask)])
def test_the_warm_up_runs_once_per_worker_process(fake_site, tmp_path, monkeypatch, kind, workers):
    import harness_test_fakes as fakes

    log = tmp_path / "warm.log"
    monkeypatch.setenv("HARNESS_FAKE_WARM_LOG", str(log))
    items = [{"value": v} for v in range(8)]
    with make_executor(kind, workers=workers) as ex:
        results = [r for _, r in ex.run(fakes.task, items, warm_up=fakes.warm_up_logged, timeout_s=60)]
        worker_pids = {r["pid"] for r in results}
        pids = log.read_text().split()
        assert len(pids) == len(set(pids))  # once per process
        assert worker_pids <= {int(p) for p in pids}  # every process that ran an item warmed up first
        log.unlink()
        again = list(ex.run(fakes.task, [{"value": 9}], warm_up=fakes.warm_up_logged))
        assert again and not log.exists()  # the same workers are not warmed twice


def test_a_function_attribute_is_not_a_warm_up(fake_site, tmp_path, monkeypatch):
    import harness_test_fakes as fakes

    log = tmp_path / "warm.log"
    monkeypatch.setenv("HARNESS_FAKE_WARM_LOG", str(log))
    with make_executor("process", workers=1) as ex:
        assert len(list(ex.run(fakes.task_with_attribute_warm_up, [{"value": 1}]))) == 1
    assert not log.exists()
