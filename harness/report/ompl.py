"""Export in OMPL's benchmark log format, for ``ompl_benchmark_statistics.py`` and Planner Arena.

The grammar is OMPL's "Benchmark logfile format" (EBNF in OMPL's ``benchmark`` documentation).
One log describes one experiment, so each suite experiment becomes one complete log: "planners"
are our methods (``method`` or ``method (variant)``), one run per test situation, with the run
properties

    final cost REAL       final cost of the chosen run (``nan`` if it produced none)
    loss over min REAL    the scored loss over min in percent (a failed run scores the worst goal)
    chosen goal INTEGER   chosen yaw index, -1 for a trajectory initialisation
    collision free BOOLEAN
    time REAL             choosing time plus the chosen optimizer run's wall time, seconds

An excluded situation (every goal failed) keeps its run with empty values, which OMPL reads as
NULL. The optional blocks the grammar allows — experiment properties, enum types and progress
properties — are omitted because we have none.

``ompl.log`` concatenates the experiments' logs; OMPL's script reads one experiment per file, so
a multi-experiment suite also gets ``ompl/<experiment>.log``, one complete log each.
"""

from __future__ import annotations

import json
import math
import platform
import socket
from typing import Any, Mapping, Sequence

import numpy as np

import harness
from harness.evaluation import ExperimentResult, MethodResult

RUN_PROPERTIES = (
    ("final cost", "REAL"),
    ("loss over min", "REAL"),
    ("chosen goal", "INTEGER"),
    ("collision free", "BOOLEAN"),
    ("time", "REAL"),
)


def _real(x: Any) -> str:
    if x is None:
        return ""
    v = float(x)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _multi_line(lines: Sequence[str]) -> list[str]:
    # the terminator must stay unique and every string non-empty
    body = [ln.rstrip() for ln in lines if ln.strip() and not ln.startswith("|>>>")] or ["(none)"]
    return ["<<<|", *body, "|>>>"]


def planner_name(result: MethodResult) -> str:
    return result.method if result.variant is None else f"{result.method} ({result.variant})"


def _run_line(row: Mapping[str, Any]) -> str:
    if bool(row["excluded"]):
        values = [""] * len(RUN_PROPERTIES)
    else:
        choose_s = float(row["choose_ms"]) / 1e3 if np.isfinite(row["choose_ms"]) else 0.0
        wall = float(row["run_wall_s"]) if np.isfinite(row["run_wall_s"]) else 0.0
        values = [_real(row["chosen_cost"]), _real(row["loss_over_min_pct"]), str(int(row["chosen_yaw_index"])),
                  "1" if bool(row["collision_free"]) else "0", _real(choose_s + wall)]
    return "".join(f"{v}; " for v in values)  # every value is followed by "; " (run_measurement)


def experiment_log(result: ExperimentResult, *, suite_name: str, setup: Sequence[str], seed: int,
                   time_limit_s: float, created: str, host: str | None = None) -> str:
    """One complete benchmark log (the grammar's ``logfile``) for one experiment."""
    runs_per_planner = {len(m.choices) for m in result.methods}
    total = sum(float(m.fit_s) + float(np.nansum(m.choices["choose_ms"].to_numpy(dtype=float))) / 1e3
                + float(np.nansum(m.choices["run_wall_s"].to_numpy(dtype=float))) for m in result.methods)
    cpu = _one_line(platform.processor() or platform.machine() or "unknown")
    lines = [
        f"goalset-harness version {harness.__version__}",
        f"Experiment {_one_line(result.name).replace(' ', '_')}",
        f"Running on {_one_line(host or socket.gethostname() or 'UNKNOWN').replace(' ', '_')}",
        f"Starting at {created}",
        *_multi_line([f"suite {suite_name}", f"experiment {result.name}", *setup]),
        *_multi_line([f"{cpu}, {platform.system()} {platform.release()}, Python {platform.python_version()}"]),
        f"{int(seed)} is the random seed",
        f"{_real(time_limit_s)} seconds per run",
        "-1 MB per run",  # no memory limit
    ]
    if len(runs_per_planner) == 1:  # optional in the grammar; only true when every planner has it
        lines.append(f"{runs_per_planner.pop()} runs per planner")
    lines.append(f"{_real(total)} seconds spent to collect the data")
    lines.append(f"{len(result.methods)} planners")
    for m in result.methods:
        common = [f"variant = {m.variant or 'none'}",
                  f"hyperparameters = {json.dumps(m.hyperparameters, sort_keys=True, default=str)}",
                  f"fit time = {_real(m.fit_s)}"]
        lines += [_one_line(planner_name(m)), f"{len(common)} common properties", *map(_one_line, common)]
        lines.append(f"{len(RUN_PROPERTIES)} properties for each run")
        lines += [f"{name} {kind}" for name, kind in RUN_PROPERTIES]
        lines.append(f"{len(m.choices)} runs")
        lines += [_run_line(row) for row in m.choices.to_dict("records")]
        lines.append(".")
    return "\n".join(lines) + "\n"


def ompl_logs(experiments: Sequence[ExperimentResult], *, suite_name: str, setup: Sequence[str], seed: int,
              time_limit_s: float, created: str, host: str | None = None) -> dict[str, str]:
    """``{experiment name: log text}`` in suite order."""
    return {e.name: experiment_log(e, suite_name=suite_name, setup=setup, seed=seed, time_limit_s=time_limit_s,
                                   created=created, host=host) for e in experiments}
