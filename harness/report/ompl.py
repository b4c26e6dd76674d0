"""Export in OMPL's benchmark log format, for ``ompl_benchmark_statistics`` and Planner Arena.

The grammar is OMPL's "Benchmark logfile format" (EBNF in OMPL's ``benchmark`` documentation); the
reader it must satisfy is ``ompl.tools.readBenchmarkLog`` (``ompl`` wheel 2.0.1,
``ompl/_benchmark_statistics.py``), whose ``bestPlannerConfigs`` views average the run property
``solved`` and the run property ``time``. One log describes one experiment, so each suite
experiment becomes one complete log, named ``<suite>/<experiment>`` so that logs of several suites
parsed into one database stay separate problems in Planner Arena. "Planners" are our methods
(``method`` or ``method (variant)``), one run per test situation, with the run properties

    final cost REAL       final cost of the chosen run (``nan`` if it produced none)
    loss over min REAL    the scored loss over min in percent (a failed run scores the worst goal)
    chosen goal INTEGER   chosen yaw index, -1 for a trajectory initialisation
    collision free REAL   1 or 0; for a method scored as its exact expectation over the goals
                          (``random``, status ``expectation``) the probability of a collision-free run
    solved REAL           OMPL's own property, averaged by its ``bestPlannerConfigs`` views: 1 when
                          the chosen run is collision free and did not fail, else 0 (an expectation:
                          its probability)
    status ENUM           the chosen run's status, an index into the ``status`` enum type below
                          (Planner Arena draws an enum as a stacked bar chart)
    time REAL             choosing time plus the chosen optimizer run's wall time, seconds; empty
                          (NULL) where the run's wall time is unknown, never a made-up 0

An excluded situation (every goal failed) keeps its run: ``solved`` is 0 (nothing usable was
chosen), every other value empty, which OMPL reads as NULL.

Progress data (Planner Arena's Progress tab) is the chosen run's cost per optimizer iteration
(``OptimizerResult.cost_history``, kept in the run's artifact by the store), one sample per
iteration with the properties ``time REAL`` (the run's wall time spread evenly over its
iterations: the optimizer records no per-iteration clock), ``iteration INTEGER`` and ``cost REAL``.
A run without a stored history or wall time has an empty progress line.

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
from harness.api import FAILED_STATUSES, STATUSES
from harness.evaluation import ExperimentResult, MethodResult

RUN_PROPERTIES = (
    ("final cost", "REAL"),
    ("loss over min", "REAL"),
    ("chosen goal", "INTEGER"),
    ("collision free", "REAL"),
    ("solved", "REAL"),
    ("status", "ENUM"),
    ("time", "REAL"),
)
#: A choice's status: a run's, or "expectation" for a distribution over the goals scored by its exact
#: expectation (harness.evaluation). OMPL stores an enum type once per database, by name: new
#: statuses may only be appended.
CHOICE_STATUSES = (*STATUSES, "expectation")
STATUS_ENUM = "|".join(("status", *CHOICE_STATUSES))
PROGRESS_PROPERTIES = (("time", "REAL"), ("iteration", "INTEGER"), ("cost", "REAL"))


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


def _finite(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def run_time_s(row: Mapping[str, Any]) -> float | None:
    """Choosing time plus the chosen run's wall time; ``None`` when either is unknown."""
    choose_ms, wall = _finite(row.get("choose_ms")), _finite(row.get("run_wall_s"))
    return None if choose_ms is None or wall is None else choose_ms / 1e3 + wall


def _run_line(row: Mapping[str, Any]) -> str:
    if bool(row["excluded"]):
        values = [""] * len(RUN_PROPERTIES)
        values[4] = "0"  # solved: nothing usable was chosen
    else:
        status = str(row["status"])
        free = float(row["collision_free"])  # a flag, or a probability for an expectation
        failed = bool(row["failed"]) or status in FAILED_STATUSES
        values = [_real(row["chosen_cost"]), _real(row["loss_over_min_pct"]), str(int(row["chosen_yaw_index"])),
                  _real(free), _real(0.0 if failed else free),
                  str(CHOICE_STATUSES.index(status)) if status in CHOICE_STATUSES else "", _real(run_time_s(row))]
    return "".join(f"{v}; " for v in values)  # every value is followed by "; " (run_measurement)


def _progress_line(row: Mapping[str, Any], histories: Mapping[str, Sequence[float]],
                   made: dict[tuple[str, float], str] | None = None) -> str:
    """The run's cost per iteration as OMPL progress points; ``made`` keeps the lines already
    written by run and wall time (the methods that chose the same goal chose the same run: in
    fig9_main each line was formatted ~5 times, a million numbers, a second of the driver's time)."""
    key = str(row.get("run_key") or "")
    history = histories.get(key)
    wall = _finite(row.get("run_wall_s"))
    if bool(row["excluded"]) or history is None or len(history) == 0 or wall is None:
        return ""
    if made is not None and (key, wall) in made:
        return made[(key, wall)]
    n = len(history)
    # progress rows are keyed by (run, time) in OMPL's database: times must be distinct
    times = np.linspace(0.0, wall, n) if n > 1 else np.array([wall])
    # repr of a Python float is _real's text for every float, nan and the infinities included
    line = "".join(f"{t!r},{i},{c!r},;" for i, (t, c) in
                   enumerate(zip(times.tolist(), np.asarray(history, dtype=float).tolist())))
    if made is not None:
        made[(key, wall)] = line
    return line


def experiment_log(result: ExperimentResult, *, suite_name: str, setup: Sequence[str], seed: int,
                   time_limit_s: float, created: str, host: str | None = None,
                   cost_histories: Mapping[str, Sequence[float]] | None = None) -> str:
    """One complete benchmark log (the grammar's ``logfile``) for one experiment.

    ``cost_histories`` (run key -> cost per iteration) adds the progress block to every planner.
    """
    runs_per_planner = {len(m.choices) for m in result.methods}
    total = sum(float(m.fit_s) + float(np.nansum(m.choices["choose_ms"].to_numpy(dtype=float))) / 1e3
                + float(np.nansum(m.choices["run_wall_s"].to_numpy(dtype=float))) for m in result.methods)
    cpu = _one_line(platform.processor() or platform.machine() or "unknown")
    lines = [
        f"goalset-harness version {harness.__version__}",
        f"Experiment {_one_line(f'{suite_name}/{result.name}').replace(' ', '_')}",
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
    lines += ["1 enum types", STATUS_ENUM]
    lines.append(f"{len(result.methods)} planners")
    made: dict[tuple[str, float], str] = {}
    for m in result.methods:
        common = [f"variant = {m.variant or 'none'}",
                  f"hyperparameters = {json.dumps(m.hyperparameters, sort_keys=True, default=str)}",
                  f"fit time = {_real(m.fit_s)}"]
        lines += [_one_line(planner_name(m)), f"{len(common)} common properties", *map(_one_line, common)]
        lines.append(f"{len(RUN_PROPERTIES)} properties for each run")
        lines += [f"{name} {kind}" for name, kind in RUN_PROPERTIES]
        lines.append(f"{len(m.choices)} runs")
        records = m.choices.to_dict("records")
        lines += [_run_line(row) for row in records]
        if cost_histories is not None:
            lines.append(f"{len(PROGRESS_PROPERTIES)} progress properties for each run")
            lines += [f"{name} {kind}" for name, kind in PROGRESS_PROPERTIES]
            lines.append(f"{len(records)} runs")
            lines += [_progress_line(row, cost_histories, made) for row in records]
        lines.append(".")
    return "\n".join(lines) + "\n"


def ompl_logs(experiments: Sequence[ExperimentResult], *, suite_name: str, setup: Sequence[str], seed: int,
              time_limit_s: float, created: str, host: str | None = None,
              cost_histories: Mapping[str, Sequence[float]] | None = None) -> dict[str, str]:
    """``{experiment name: log text}`` in suite order."""
    return {e.name: experiment_log(e, suite_name=suite_name, setup=setup, seed=seed, time_limit_s=time_limit_s,
                                   created=created, host=host, cost_histories=cost_histories)
            for e in experiments}
