"""Lean driver (issue 19 item 2): ``harness validate`` imports only the plugin modules a suite
names, through the entry-point declarations, and torch only when a neural net is fitted; the plain
reference is validation as it was before: every plugin module imported first (what ``harness list``
still does) and torch with them (the neural net's module imported it at its top).

Target (never asserted): ``harness validate`` <= 1 s. Run with
``python -m pytest benchmarks/test_lean_driver.py --benchmark-only -s``.
"""

from __future__ import annotations

import json
import os
import sys

import pytest

from benchmarks.proc_timing import python, run_concurrently

SUITES = ["scenarios/smoke.yaml", "scenarios/fig9_main.yaml"]
_PROBE = """
import json, sys
{before}
from harness.plugins import get_plugin_manager
from harness.suite import load_suite
load_suite({suite!r}, plugins=get_plugin_manager(lazy={lazy}))
print(json.dumps({{m: m in sys.modules for m in ("torch", "sklearn", "numba", "pybullet")}}))
"""


@pytest.mark.parametrize("suite", SUITES)
@pytest.mark.parametrize("how", ["cli", "reference-full-scan"])
def test_validate_wall_time(benchmark, suite, how):
    if how == "cli":
        cmd = [sys.executable, "-m", "harness", "validate", suite]
        probe = python(_PROBE.format(suite=suite, lazy=True, before=""))
    else:
        cmd = probe = python(_PROBE.format(suite=suite, lazy=False, before="import torch"))
    timed = benchmark.pedantic(lambda: run_concurrently([cmd]), rounds=3, iterations=1)
    benchmark.extra_info.update({"wall_s": timed.wall_s, "cpu_s": timed.cpu_s, "max_rss_mib": timed.max_rss_mib,
                                 "imported": json.loads(run_concurrently([probe]).outputs[0]),
                                 "load_average_1min": os.getloadavg()[0]})
