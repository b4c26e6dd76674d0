"""The process executor's time limit with the "started" message sent only for a worker's first
item per (function, warm-up): the warm-up stays outside the limit, later items are still timed
(docs/design.md §7; issue 19 item 3 made the driver cheaper per result)."""

from __future__ import annotations

import time

import pytest

from harness.executors import RunFailure, make_executor

pytestmark = pytest.mark.slow  # spawns worker processes


def slow_warm_up(item) -> None:
    time.sleep(2.5)


def test_a_slow_warm_up_is_outside_the_time_limit_and_later_items_are_timed(fake_site):
    import harness_test_fakes as fakes

    with make_executor("process", workers=1) as ex:
        got = dict((i["value"], r) for i, r in ex.run(fakes.task, [{"value": 1}], timeout_s=1.5,
                                                      warm_up=slow_warm_up))
        assert isinstance(got[1], dict), got  # 2.5 s of warm-up, yet not a timeout
        items = [{"value": 2}, {"value": 3}, {"value": 4, "sleep": 30}, {"value": 5}]
        got = dict((i["value"], r) for i, r in ex.run(fakes.task, items, timeout_s=1.5, warm_up=slow_warm_up))
        assert isinstance(got[4], RunFailure) and got[4].status == "timeout", got
        assert all(isinstance(got[v], dict) for v in (2, 3, 5)), got
