"""Executors: same results for any kind, worker count and order; lazy bounded submission."""

from __future__ import annotations

import random
import sys
import threading

import pytest

from harness.errors import BadInputError
from harness.executors import RunFailure, make_executor
from tests.experience.dask_cluster import needs_dask


def _results(kind, items, workers=None, **kw):
    import harness_test_fakes as fakes

    with make_executor(kind, workers=workers) as ex:
        return {item["value"]: result for item, result in ex.run(fakes.task, items, timeout_s=60, **kw)}


@pytest.mark.parametrize("kind,workers", [("process", 1), ("process", 2), pytest.param("dask", 2, marks=needs_dask)])
def test_every_executor_gives_identical_results_in_any_order(fake_site, kind, workers):
    items = [{"value": v} for v in range(24)]
    reference = _results("serial", items)
    shuffled = items[:]
    random.Random(workers).shuffle(shuffled)
    got = _results(kind, shuffled, workers)
    assert {v: r["digest"] for v, r in got.items()} == {v: r["digest"] for v, r in reference.items()}
    # workers are single-threaded and reused across items (warm-up once per worker)
    assert {r["threads"] for r in got.values()} == {"1"}
    assert len({r["pid"] for r in got.values()}) <= workers


def test_items_are_consumed_lazily_within_the_window(fake_site):
    import harness_test_fakes as fakes

    pulled = []

    def items():
        for v in range(20):
            pulled.append(v)
            yield {"value": v, "sleep": 0.01}

    workers, window = 2, 3
    with make_executor("process", workers=workers) as ex:
        seen = 0
        for _, result in ex.run(fakes.task, items(), window=window, timeout_s=60):
            seen += 1
            # never more than `window` items taken beyond those the workers have finished. The
            # results that arrive in one poll (at most `window`: only that many are in flight) are
            # all finished, and the window refilled, before the first of them is handed back, so
            # the consumer's count may lag the finished count by up to window - 1
            assert len(pulled) <= seen + window + (window - 1)
        assert seen == 20


def test_an_exception_in_the_task_is_an_error_value(fake_site):
    import harness_test_fakes as fakes

    for kind in ("serial", "process"):
        with make_executor(kind, workers=1) as ex:
            [(_, result)] = list(ex.run(fakes.raising_task, [7], timeout_s=60))
        assert isinstance(result, RunFailure) and result.status == "error"
        assert "KeyError" in result.message and "task 7 raised" in result.message


def test_unknown_executor_names_the_known_ones():
    with pytest.raises(BadInputError, match="(?i)did you mean 'process'"):
        make_executor("proces")


def test_a_released_worker_leaves_at_once_with_its_output_flushed(fake_site, tmp_path, capfd):
    """Closing the pool ends each worker without the interpreter's teardown (exit handlers, module
    finalisation: ~0.5 s with torch and numba loaded, which the end of every run waited for), yet
    with exit code 0, every result delivered and what it wrote to its streams flushed."""
    import harness_test_fakes as fakes

    marker = tmp_path / "exit-handler-ran"
    items = [{"value": v, "text": f"<trace {v}>", "marker": str(marker)} for v in range(4)]
    with make_executor("process", workers=2) as ex:
        got = {item["value"]: result for item, result in ex.run(fakes.task_leaving_traces, items, timeout_s=60)}
        processes = [w.process for w in ex._pool]
    assert sorted(got) == [0, 1, 2, 3] and not any(isinstance(r, RunFailure) for r in got.values())
    assert processes and all(p.exitcode == 0 for p in processes)
    err = capfd.readouterr().err
    assert all(f"<trace {v}>" in err for v in range(4))
    assert not marker.exists()


@pytest.mark.parametrize("kind,workers", [("serial", None), ("process", 2), pytest.param("dask", 2, marks=needs_dask)])
def test_a_feed_grows_while_its_results_come_back(fake_site, kind, workers):
    """Items the consumer puts into a Feed after seeing results are run in the same run, which
    ends once the feed is empty and nothing is in flight (the methods stage's refits)."""
    import harness_test_fakes as fakes

    from harness.executors import Feed

    feed = Feed({"value": v} for v in range(4))
    seen = []
    with make_executor(kind, workers=workers) as ex:
        for item, result in ex.run(fakes.task, feed, window=2, timeout_s=60):
            assert not isinstance(result, RunFailure), result
            seen.append(item["value"])
            if item["value"] < 4:  # each first item brings a follow-up, put in front of the rest
                feed.put({"value": 10 + item["value"]}, first=item["value"] % 2 == 0)
    assert sorted(seen) == [0, 1, 2, 3, 10, 11, 12, 13]
    assert len(feed) == 0
    # a follow-up runs after the item that brought it
    assert all(seen.index(10 + v) > seen.index(v) for v in range(4))


def test_an_exhausted_iterator_is_not_asked_again(fake_site):
    """Only a Feed is asked again after it ran dry: a generator's StopIteration ends its supply."""
    import harness_test_fakes as fakes

    asked = []

    class Once:
        def __iter__(self):
            return self

        def __next__(self):
            asked.append(len(asked))
            if len(asked) > 2:
                raise StopIteration
            return {"value": len(asked)}

    with make_executor("process", workers=2) as ex:
        assert len(list(ex.run(fakes.task, Once(), window=1, timeout_s=60))) == 2
    assert len(asked) == 3


_PER_THREAD = threading.local()


def _thread_id(item):
    """A token of the calling thread's own (a thread's ident can be reused by the next thread)."""
    import uuid

    if not hasattr(_PER_THREAD, "token"):
        _PER_THREAD.token = uuid.uuid4().hex
    return _PER_THREAD.token


def test_a_dask_workers_items_share_one_run_thread_until_one_times_out():
    """A run keeps per-thread state (pinocchio Data, posed hulls, the collision checker), so a dask
    worker thread's items run in one long-lived helper thread; one that outlives its time limit
    keeps that thread, and the next item gets a new one."""
    from harness.executors import _dask_task, _TimedOut

    first = [_dask_task(_thread_id, None, i, 10.0) for i in range(3)]
    assert len(set(first)) == 1 and first[0] != _thread_id(None)
    release = threading.Event()
    try:
        assert isinstance(_dask_task(lambda item: release.wait(10), None, 0, 0.05), _TimedOut)
        after = _dask_task(_thread_id, None, 0, 10.0)
        assert after not in (first[0], _thread_id(None))
        assert _dask_task(_thread_id, None, 1, 10.0) == after
        failed = _dask_task(lambda item: 1 / 0, None, 0, 10.0)  # a failing item is its result
        assert isinstance(failed, RunFailure) and "ZeroDivisionError" in failed.message
        exited = _dask_task(lambda item: sys.exit(3), None, 0, 10.0)  # ... even one that exits
        assert isinstance(exited, RunFailure) and "SystemExit" in exited.message
        assert _dask_task(_thread_id, None, 2, 10.0) == after
    finally:
        release.set()


@pytest.mark.parametrize("kind", ["serial", "process"])
def test_workers_started_ahead_are_the_ones_the_first_run_uses(fake_site, kind):
    """start_workers() spawns the pool at once (a run overlaps their start-up with its own work);
    the first run then starts no worker of its own and gives the serial executor's results."""
    import harness_test_fakes as fakes

    items = [{"value": v} for v in range(8)]
    reference = _results("serial", items)
    with make_executor(kind, workers=2) as ex:
        ex.start_workers()
        early = [w.process.pid for w in getattr(ex, "_pool", [])]
        assert len(early) == (2 if kind == "process" else 0)
        got = {item["value"]: result for item, result in ex.run(fakes.task, items, timeout_s=60)}
        assert [w.process.pid for w in getattr(ex, "_pool", [])] == early  # no worker spawned by run()
    assert {v: r["digest"] for v, r in got.items()} == {v: r["digest"] for v, r in reference.items()}
    if kind == "process":
        assert {r["pid"] for r in got.values()} <= set(early)
