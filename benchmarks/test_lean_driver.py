"""Lean driver (issue 19 item 2): ``harness validate`` imports only the plugin modules a suite names,
through the entry-point declarations, and none of the heavy libraries: the plugin base classes no
longer import scikit-learn (harness.api.Estimator), and pandas, scipy, numba, pinocchio, fcl and torch
are imported where a fit, a sample, a solve or a table needs them. ``harness list`` imports every
plugin module, and with them none of those libraries either.

Beside each command, plain references that time the same command in a process that first imports
what it used to:

* ``reference-eager-imports``: the libraries the plugin modules and the core imported at their top
  before (scikit-learn through ``sklearn.base``, pandas, scipy.spatial, numba, pinocchio, fcl);
* ``reference-full-scan`` (validate): those and torch, with every plugin module imported first, as
  validation was before the lazy plugin manager.

Target (never asserted): ``harness validate`` <= 1 s. Run with
``python -m pytest benchmarks/test_lean_driver.py --benchmark-only -s``; the ratio of a command to its
reference in one run is the figure to quote on a shared machine.
"""

from __future__ import annotations

import json
import os
import sys

import pytest

from benchmarks.proc_timing import REPO, python, run_concurrently

SUITES = ["scenarios/smoke.yaml", "scenarios/fig9_main.yaml"]
HEAVY = ("sklearn", "pandas", "scipy", "numba", "pinocchio", "fcl", "torch", "pybullet")
EAGER = "import sklearn.base, pandas, scipy.spatial.transform, numba, pinocchio, fcl"
_CLI = """
import json, sys
{before}
from harness.plugins import get_plugin_manager
{scan}
from harness.cli import cli
try:
    cli({args!r}, standalone_mode=False)
finally:
    print(json.dumps({{m: m in sys.modules for m in {heavy!r}}}), file=sys.stderr)
"""
HOW = {
    "cli": ("", ""),
    "reference-eager-imports": (EAGER, ""),
    "reference-full-scan": (EAGER + ", torch", "get_plugin_manager(lazy=False)"),
}


def _command(args: list[str], how: str) -> list[str]:
    if how == "cli":
        return [sys.executable, "-m", "harness", *args]
    before, scan = HOW[how]
    return python(_CLI.format(before=before, scan=scan, args=args, heavy=HEAVY))


def _imported(args: list[str]) -> dict[str, bool]:
    """What the lean command leaves in sys.modules (in a separate, untimed process)."""
    import subprocess

    code = _CLI.format(before="", scan="", args=args, heavy=HEAVY)
    out = subprocess.run(python(code), capture_output=True, text=True, check=True, cwd=REPO)
    return json.loads(out.stderr.strip().splitlines()[-1])


def _time(benchmark, args: list[str], how: str) -> None:
    cmd = _command(args, how)
    timed = benchmark.pedantic(lambda: run_concurrently([cmd]), rounds=5, iterations=1)
    benchmark.extra_info.update({"wall_s": timed.wall_s, "cpu_s": timed.cpu_s, "max_rss_mib": timed.max_rss_mib,
                                 "load_average_1min": os.getloadavg()[0]})
    if how == "cli":
        benchmark.extra_info["imported"] = _imported(args)


@pytest.mark.parametrize("suite", SUITES)
@pytest.mark.parametrize("how", list(HOW))
def test_validate_wall_time(benchmark, suite, how):
    _time(benchmark, ["validate", suite], how)


@pytest.mark.parametrize("how", ["cli", "reference-eager-imports"])
def test_list_wall_time(benchmark, how):
    _time(benchmark, ["list", "--json"], how)
