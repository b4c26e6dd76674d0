"""ompl.log follows OMPL's "Benchmark logfile format" EBNF (issue 8 item 4) and is read by OMPL's
own parser (issue 18 item 1).

The parser below is written from the grammar, production by production, and is strict: any line
that does not match the production expected at that point fails the test. The last tests run
``ompl.tools.readBenchmarkLog`` / ``computeViews`` (the ``ompl`` wheel, ``interop`` extra) and skip
with a reason when it is not installed.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest

from harness.api import STATUSES
from harness.report import write_outputs
from harness.report.explore import ReportData

from tests.helpers import make_suite, runs_table

NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
INT = r"[-+]?\d+"
TYPE = r"(BOOLEAN|INTEGER|REAL|ENUM)"
DATA = rf"(?:{NUM}|inf|nan|)"


class GrammarError(AssertionError):
    pass


class Lines:
    def __init__(self, text: str):
        if not text.endswith("\n"):
            raise GrammarError("a log ends with EOL")
        self.lines = text[:-1].split("\n")
        self.i = 0

    def done(self) -> bool:
        return self.i >= len(self.lines)

    def peek(self) -> str | None:
        return None if self.done() else self.lines[self.i]

    def take(self, pattern: str, what: str) -> re.Match:
        line = self.peek()
        m = re.fullmatch(pattern, line) if line is not None else None
        if m is None:
            raise GrammarError(f"line {self.i + 1}: expected {what}, got {line!r}")
        self.i += 1
        return m

    def maybe(self, pattern: str) -> re.Match | None:
        line = self.peek()
        m = re.fullmatch(pattern, line) if line is not None else None
        if m is not None:
            self.i += 1
        return m

    def multi_line(self, what: str) -> list[str]:
        self.take(r"<<<\|", f"{what} (<<<|)")
        out = []
        while self.peek() is not None and not self.peek().startswith("|>>>"):
            out.append(self.lines[self.i])
            if not out[-1]:
                raise GrammarError(f"line {self.i + 1}: strings ::= string EOL needs a non-empty string")
            self.i += 1
        self.take(r"\|>>>", f"end of {what} (|>>>)")
        if not out:
            raise GrammarError(f"{what}: strings needs at least one string")
        return out


def _value(text: str, kind: str):
    if text == "":
        return None
    if kind in ("INTEGER", "ENUM"):
        return int(text)
    if kind == "BOOLEAN":
        if text not in ("0", "1"):
            raise GrammarError(f"BOOLEAN value {text!r}")
        return text == "1"
    return float(text)


def parse_logfile(src: Lines) -> dict:
    """logfile ::= preamble planners_data"""
    log: dict = {}
    v = src.maybe(r"(\S+) version (\S+)")
    log["version"] = v.groups() if v else None
    log["experiment"] = src.take(r"Experiment (\S+)", "experiment").group(1)
    n_props = src.maybe(r"(\d+) experiment properties")
    log["properties"] = {}
    for _ in range(int(n_props.group(1)) if n_props else 0):
        m = src.take(rf"(.+) {TYPE}=({NUM})", "exp_property")
        log["properties"][m.group(1)] = m.group(3)
    log["host"] = src.take(r"Running on (\S+)", "hostname").group(1)
    log["date"] = src.take(r"Starting at (.+)", "date").group(1)
    log["setup"] = src.multi_line("setup")
    log["cpuinfo"] = src.multi_line("cpuinfo") if src.peek() == "<<<|" else None
    log["seed"] = int(src.take(rf"({INT}) is the random seed", "random_seed").group(1))
    log["time_limit"] = float(src.take(rf"({NUM}) seconds per run", "time_limit").group(1))
    log["memory_limit"] = float(src.take(rf"({NUM}) MB per run", "memory_limit").group(1))
    n_runs = src.maybe(rf"({INT}) runs per planner")
    log["runs_per_planner"] = int(n_runs.group(1)) if n_runs else None
    log["total_time"] = float(src.take(rf"({NUM}) seconds spent to collect the data", "total_time").group(1))
    n_enums = src.maybe(rf"({NUM}) enum types?")
    log["enums"] = [src.take(r"[^|\s]+(?:\|[^|]+)+", "enum").group(0) for _ in range(int(n_enums.group(1)) if n_enums else 0)]
    n_planners = int(src.take(rf"({INT}) planners", "num_planners").group(1))
    log["planners"] = []
    for _ in range(n_planners):
        p = {"name": src.take(r"(.+)", "planner_name").group(1)}
        n_common = int(src.take(rf"({INT}) common properties", "common properties count").group(1))
        p["common"] = dict(src.take(r"(.+?) = (.*)", "planner_property").groups() for _ in range(n_common))
        n_run_props = int(src.take(rf"({INT}) properties for each run", "run properties count").group(1))
        if n_run_props < 1:
            raise GrammarError("run_properties ::= property | property run_properties (at least one)")
        p["properties"] = [src.take(rf"(.+) {TYPE}", "property").groups() for _ in range(n_run_props)]
        n = int(src.take(rf"({INT}) runs", "runs count").group(1))
        p["runs"] = []
        for _ in range(n):
            line = src.take(rf"(?:{DATA}; )+", "run_measurement").group(0)
            values = line.split("; ")[:-1]
            if len(values) != n_run_props:
                raise GrammarError(f"run has {len(values)} values for {n_run_props} properties")
            p["runs"].append({name: _value(v, kind) for (name, kind), v in zip(p["properties"], values)})
        p["progress"] = None
        if src.peek() != ".":
            n_prog = int(src.take(rf"({INT}) progress properties for each run", "progress properties").group(1))
            names = [src.take(rf"(.+) {TYPE}", "progress property").groups() for _ in range(n_prog)]
            p["progress"] = []
            for _ in range(int(src.take(rf"({INT}) runs", "progress runs").group(1))):
                line = src.take(rf"(?:(?:{DATA},)+;)*", "progress_measurement").group(0)
                samples = [x.split(",")[:-1] for x in line.split(";")[:-1]]
                if any(len(x) != n_prog for x in samples):
                    raise GrammarError(f"progress sample with the wrong number of values: {line!r}")
                p["progress"].append([{n: _value(v, k) for (n, k), v in zip(names, x)} for x in samples])
        src.take(r"\.", "end of planner data (.)")
        log["planners"].append(p)
    return log


def parse_logs(text: str) -> list[dict]:
    src = Lines(text)
    logs = []
    while not src.done():
        logs.append(parse_logfile(src))
    return logs


# ------------------------------------------------------------------------------------------------
@pytest.fixture
def run_dir(tmp_path, tables, main_experiment, similarity_experiments, dataset):
    suite, path = make_suite(tmp_path)
    out = tmp_path / "run"
    experiments = [main_experiment, *similarity_experiments]
    write_outputs(out, suite, path, experiments, runs_table(*tables.values()), None, dataset, figures=False)
    return out, experiments


def test_ompl_log_follows_the_grammar(run_dir):
    out, experiments = run_dir
    logs = parse_logs((out / "ompl.log").read_text())
    assert [log["experiment"] for log in logs] == [f"synthetic/{e.name}" for e in experiments]
    for log, exp in zip(logs, experiments):
        assert log["enums"] == ["status|" + "|".join((*STATUSES, "expectation"))]
        statuses = log["enums"][0].split("|")[1:]
        assert log["version"][0] == "goalset-harness"
        assert log["setup"][0] == "suite synthetic" and log["time_limit"] == 120.0
        assert log["runs_per_planner"] == 8
        assert [p["name"] for p in log["planners"]] == [m.label for m in exp.methods]
        for p, m in zip(log["planners"], exp.methods):
            assert p["properties"] == [("final cost", "REAL"), ("loss over min", "REAL"),
                                       ("chosen goal", "INTEGER"), ("collision free", "REAL"),
                                       ("solved", "REAL"), ("status", "ENUM"), ("time", "REAL")]
            assert p["progress"] is None  # no cost histories given
            assert p["common"]["variant"] == (m.variant or "none")
            assert len(p["runs"]) == len(m.choices) == 8  # one run per test situation
            for run, choice in zip(p["runs"], m.choices.to_dict("records")):
                if choice["excluded"]:
                    assert run.pop("solved") == 0.0  # nothing usable was chosen
                    assert set(run.values()) == {None}  # empty data: NULL in OMPL's database
                    continue
                assert statuses[run["status"]] == choice["status"]
                assert run["solved"] == (0.0 if choice["failed"] else float(choice["collision_free"]))
                assert run["chosen goal"] == choice["chosen_yaw_index"]
                assert run["collision free"] == float(choice["collision_free"])
                assert math.isclose(run["loss over min"], choice["loss_over_min_pct"], rel_tol=1e-12)
                assert math.isclose(run["final cost"], choice["chosen_cost"], rel_tol=1e-12)
                if np.isfinite(choice["run_wall_s"]):
                    assert math.isclose(run["time"], choice["choose_ms"] / 1e3 + choice["run_wall_s"], rel_tol=1e-9)
                else:  # unknown run time: empty (NULL), never a made-up 0
                    assert run["time"] is None


def test_one_complete_log_per_experiment_for_ompl_tools(run_dir):
    out, experiments = run_dir
    for exp in experiments:
        (log,) = parse_logs((out / "ompl" / f"{exp.name}.log").read_text())
        assert log["experiment"] == f"synthetic/{exp.name}"


def test_trajectory_choices_are_goal_minus_one(run_dir):
    out, experiments = run_dir
    (main, *_) = parse_logs((out / "ompl.log").read_text())
    nn = next(p for p in main["planners"] if p["name"] == "nearest_neighbour")
    assert {r["chosen goal"] for r in nn["runs"] if r["chosen goal"] is not None} == {-1}


def test_the_parser_rejects_what_the_grammar_does_not_allow(run_dir):
    out, _ = run_dir
    text = (out / "ompl" / "main.log").read_text()
    for broken in (text.replace(" is the random seed", " random seed", 1),
                   text.replace("; \n", ";\n", 1),
                   text.replace("\n.\n", "\n", 1),
                   text.replace("7 properties for each run", "6 properties for each run", 1)):
        with pytest.raises(GrammarError):
            parse_logs(broken)


def test_nan_cost_of_a_failed_run_is_written_as_nan(tmp_path, tables, dataset):
    from harness.api import Choice, Learner
    from harness.evaluation import MethodRun, evaluate_experiment

    class Traj(Learner):
        variants = (None,)

        def __init__(self, variant=None):
            self.variant = variant

        def fit(self, table):
            return self

        def choose(self, rows, rng):
            return Choice(init_trajectory=np.zeros((3, 7)))

    def crashing(sid, init):
        return {"cost": float("nan"), "collision_free": False, "status": "crashed", "run_key": ""}

    exp = type("E", (), {"name": "crash", "similarity": None, "goal_counts": None})()
    result = evaluate_experiment(exp, [(Traj, MethodRun("nearest_neighbour"))], tables["train"], None,
                                 tables["test"], crashing, seed=0)
    suite, path = make_suite(tmp_path)
    write_outputs(tmp_path / "o", suite, path, [result], pd.DataFrame(), None, dataset, figures=False)
    (log,) = parse_logs((tmp_path / "o" / "ompl.log").read_text())
    runs = [r for r in log["planners"][0]["runs"] if r["final cost"] is not None]
    assert runs and all(math.isnan(r["final cost"]) and r["collision free"] == 0.0 and r["solved"] == 0.0
                        for r in runs)
    assert all(r["loss over min"] > 0 for r in runs)  # scored as the worst goal


def test_a_run_time_that_was_not_recorded_is_empty_not_zero(main_experiment):
    import copy

    from harness.report.ompl import experiment_log

    result = copy.deepcopy(main_experiment)
    nn = next(m for m in result.methods if m.method == "nearest_neighbour")
    nn.choices["run_wall_s"] = np.nan  # a runner that reports no wall time
    (log,) = parse_logs(experiment_log(result, suite_name="s", setup=["x"], seed=0, time_limit_s=1.0,
                                       created="2026-01-01T00:00:00Z"))
    planners = {p["name"]: p for p in log["planners"]}
    assert all(r["time"] is None for r in planners["nearest_neighbour"]["runs"])
    others = [r["time"] for name, p in planners.items() if name != "nearest_neighbour" for r in p["runs"]]
    assert [t for t in others if t is not None] and all(t is None or t > 0.0 for t in others)


def _histories(experiments):
    keys = {k for e in experiments for m in e.methods for k in m.choices["run_key"] if k}
    # a decreasing cost per iteration, a different length per run
    return {k: list(np.linspace(2.0, 1.0, 3 + i % 5)) for i, k in enumerate(sorted(keys))}


@pytest.fixture
def run_dir_with_progress(tmp_path, tables, main_experiment, similarity_experiments, dataset):
    suite, path = make_suite(tmp_path)
    out = tmp_path / "run"
    experiments = [main_experiment, *similarity_experiments]
    histories = _histories(experiments)
    write_outputs(out, suite, path, experiments, runs_table(*tables.values()), None, dataset, figures=False,
                  report_data=ReportData(cost_histories=histories))
    return out, experiments, histories


def test_progress_lines_are_the_chosen_runs_cost_per_iteration(run_dir_with_progress):
    out, experiments, histories = run_dir_with_progress
    (main, *_) = parse_logs((out / "ompl.log").read_text())
    checked = 0
    for p, m in zip(main["planners"], experiments[0].methods):
        assert len(p["progress"]) == len(m.choices)
        for samples, choice in zip(p["progress"], m.choices.to_dict("records")):
            history = histories.get(choice["run_key"])
            if choice["excluded"] or history is None or not np.isfinite(choice["run_wall_s"]):
                assert samples == []
                continue
            assert [s["cost"] for s in samples] == pytest.approx(history)
            assert [s["iteration"] for s in samples] == list(range(len(history)))
            times = [s["time"] for s in samples]
            assert times[0] == 0.0 and times[-1] == pytest.approx(choice["run_wall_s"])
            assert all(b > a for a, b in zip(times, times[1:]))  # OMPL keys progress by (run, time)
            checked += 1
    assert checked > 0


@pytest.mark.extra  # needs the interop extra (skips without it)
def test_ompl_own_parser_reads_the_log_and_computes_the_best_planner_views(run_dir_with_progress, tmp_path):
    tools = pytest.importorskip("ompl.tools", reason="OMPL's parser needs the ompl wheel: pip install -e '.[interop]'")
    import sqlite3

    out, experiments, histories = run_dir_with_progress
    db = tmp_path / "ompl.db"
    logs = [str(out / "ompl" / f"{e.name}.log") for e in experiments]
    tools.readBenchmarkLog(str(db), logs, False)
    tools.computeViews(str(db), False)
    con = sqlite3.connect(db)
    names = [r[0] for r in con.execute("SELECT name FROM experiments ORDER BY id")]
    assert names == [f"synthetic/{e.name}" for e in experiments]
    best = con.execute("SELECT plannerid, avg_solved, avg_total_time FROM bestPlannerConfigs").fetchall()
    n_planners = len({m.label for e in experiments for m in e.methods})
    assert len(best) == n_planners and all(0.0 <= s <= 1.0 for _, s, _ in best)
    per_exp = con.execute("SELECT COUNT(*) FROM bestPlannerConfigsPerExperiment").fetchone()[0]
    assert per_exp == sum(len(e.methods) for e in experiments)
    # OMPL's mean of `solved` for one planner equals ours
    m = experiments[0].methods[0]
    solved = np.where(m.choices["failed"].astype(bool), 0.0, m.choices["collision_free"].astype(float))
    got = con.execute("SELECT AVG(r.solved) FROM runs r JOIN plannerConfigs p ON p.id = r.plannerid "
                      "WHERE p.name = ? AND r.experimentid = 1", (m.label,)).fetchone()[0]
    assert got == pytest.approx(solved.mean())
    enums = con.execute("SELECT description FROM enums WHERE name = 'status' ORDER BY value").fetchall()
    assert [e[0] for e in enums] == [*STATUSES, "expectation"]
    n_progress = con.execute("SELECT COUNT(*) FROM progress").fetchone()[0]
    assert n_progress > 0


def test_a_progress_line_is_the_per_number_text_and_is_made_once_per_run():
    from harness.report.ompl import _progress_line, _real

    history = [3.5, 1e-300, float("nan"), float("inf"), -float("inf"), -2.0, 0.1 + 0.2, 123456789.123]
    row = {"run_key": "k", "run_wall_s": 0.0123, "excluded": False}
    times = np.linspace(0.0, 0.0123, len(history))
    expected = "".join(f"{_real(float(t))},{i},{_real(float(c))},;" for i, (t, c) in enumerate(zip(times, history)))
    made: dict = {}
    histories = {"k": np.array(history)}
    line = _progress_line(row, histories, made)
    assert line == expected
    assert _progress_line(row, {"k": history}) == expected
    # the same run chosen by another method: the line kept, not formatted again
    assert _progress_line(dict(row), histories, made) is line
    assert _progress_line({**row, "excluded": True}, histories, made) == ""
    assert _progress_line({**row, "run_wall_s": 0.7}, {"k": [2.0]}, made) == "0.7,0,2.0,;"  # another wall
