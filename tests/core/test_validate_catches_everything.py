"""What ``validate`` passes, ``run`` accepts (issue 16 item 1): every mistake a run would refuse is a
``FILE:LINE:COL`` problem of validation, reported in one pass together with schema problems.

Each mistake class is checked in process against the installed plugins (fast); one subprocess runs
``harness validate`` and ``harness run`` on a suite holding all of them plus schema problems, with the
fake optimizer's call log proving that no optimizer run was computed.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from harness.errors import SuiteError
from harness.plugins import get_plugin_manager
from harness.suite import load_suite

GOOD = textwrap.dedent("""\
    name: tiny
    robot: panda
    optimizer: {plugin: goalset_chomp, params: {max_iterations: 10}}
    features:
      plugins: [{plugin: minimal}]
      columns: [start_goal_distance, straight_line_obstacle_cost]
    splits:
      train: {count: 2, seed: 1}
      test: {count: 2, seed: 2}
    experiments:
      - {name: main, train: train, test: test}
    methods:
      - {learner: svm, variants: [vanilla], params: {C: 1.0}}
      - {learner: random}
    """)


def at(text: str, line: int, token: str) -> str:
    """``LINE:COL`` of ``token`` on 1-based ``line`` (columns 1-based)."""
    return f"{line}:{text.splitlines()[line - 1].index(token) + 1}"


def edit(old: str, new: str, text: str = GOOD) -> str:
    assert old in text, old
    return text.replace(old, new)


def problems(tmp_path: Path, text: str) -> list[str]:
    path = tmp_path / "suite.yaml"
    path.write_text(text)
    with pytest.raises(SuiteError) as info:
        load_suite(path, plugins=get_plugin_manager())
    return [p.removeprefix(f"{path}:") for p in info.value.problems]


def test_the_good_suite_validates():
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"good-{os.getpid()}.yaml"
    path.write_text(GOOD)
    try:
        assert load_suite(path, plugins=get_plugin_manager()).name == "tiny"
    finally:
        path.unlink()


UNKNOWN_ROBOT = edit("robot: panda", "robot: ur5")
BASELINE_VARIANT = edit("{learner: random}", "{learner: random, variants: [vanilla]}")
OPTIMIZER_PARAM = edit("max_iterations: 10", "max_iteration: 10")
LEARNER_PARAM = edit("params: {C: 1.0}", "params: {C: 1.0, gama: 2}")
VARIANT_AS_PARAM = edit("params: {C: 1.0}", "params: {variant: vanilla}")
FEATURE_PARAM = edit("{plugin: minimal}", "{plugin: minimal, params: {clearence: 0.1}}")
FEATURE_COLUMN = edit("straight_line_obstacle_cost]", "straight_line_obstacle_cots]")
OUTCOME_COLUMN = edit("straight_line_obstacle_cost]", "cost]")
EXPERIMENT_OUTCOME = edit("test: test}", "test: test, columns: [start_goal_distance, status]}")
OFF_THE_TABLE = edit("train: {count: 2, seed: 1}", "train: {count: 2, seed: 1, target: {x: [0.1, 0.2]}}")
TWICE = edit("straight_line_obstacle_cost]", "start_goal_distance]")
GOAL_COUNT = edit("test: test}", "test: test, goal_counts: [0, 2]}")
START_LENGTH = edit("train: {count: 2, seed: 1}", "train: {count: 2, seed: 1, start: {nominal: [0, 0, 0]}}")

CASES = [
    ("unknown-robot", UNKNOWN_ROBOT, at(UNKNOWN_ROBOT, 2, "robot"), "robot: Input should be 'iiwa' or 'panda'"),
    ("variants-on-a-baseline", BASELINE_VARIANT, at(BASELINE_VARIANT, 14, "vanilla"),
     "learner 'random' has no variant 'vanilla'; its variants: none: it is a baseline"),
    ("optimizer-parameter", OPTIMIZER_PARAM, at(OPTIMIZER_PARAM, 3, "max_iteration"),
     "optimizer 'goalset_chomp' has no parameter 'max_iteration'. Did you mean 'max_iterations'? Its parameters: "),
    ("learner-parameter", LEARNER_PARAM, at(LEARNER_PARAM, 13, "gama"),
     "learner 'svm' has no parameter 'gama'. Its parameters: within_pct, C, random_state"),
    ("variant-as-parameter", VARIANT_AS_PARAM, at(VARIANT_AS_PARAM, 13, "variant:"),
     "parameter 'variant' is set by the harness"),
    ("feature-parameter", FEATURE_PARAM, at(FEATURE_PARAM, 5, "clearence"),
     "feature plugin 'minimal' has no parameter 'clearence'. Did you mean 'clearance'?"),
    ("feature-column", FEATURE_COLUMN, at(FEATURE_COLUMN, 6, "straight_line_obstacle_cots"),
     "no feature plugin of this suite declares the column 'straight_line_obstacle_cots'. "
     "Did you mean 'straight_line_obstacle_cost'?"),
    ("outcome-as-feature", OUTCOME_COLUMN, at(OUTCOME_COLUMN, 6, "cost]"),
     "column 'cost' is not a feature column: outcomes and identity columns can never be learner inputs"),
    ("outcome-as-experiment-feature", EXPERIMENT_OUTCOME, at(EXPERIMENT_OUTCOME, 11, "status"),
     "column 'status' is not a feature column"),
    ("column-listed-twice", TWICE, at(TWICE, 6, "start_goal_distance]"), "column 'start_goal_distance' is listed twice"),
    ("goal-count-below-one", GOAL_COUNT, at(GOAL_COUNT, 11, "0, 2]"), "greater than or equal to 1"),
    ("target-off-the-table", OFF_THE_TABLE, at(OFF_THE_TABLE, 8, "train"), "the bottle would stand off the table"),
    ("start-of-the-wrong-length", START_LENGTH, at(START_LENGTH, 8, "train"), "start.nominal has 3 values"),
]


@pytest.mark.parametrize("text, where, fragment", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_validation_refuses_what_run_would_refuse(tmp_path, text, where, fragment):
    (problem,) = problems(tmp_path, text)
    assert problem.startswith(f"{where}: "), problem
    assert fragment in problem, problem


def test_cross_references_are_reported_together_with_schema_problems(tmp_path):
    text = edit("train: {count: 2, seed: 1}", "train: {count: many, seed: 1}", LEARNER_PARAM)
    text = edit("{learner: random}", "{learner: randon}", text)
    got = problems(tmp_path, text)
    assert [g.split(": ", 1)[0] for g in got] == [at(text, 8, "count"), at(text, 13, "gama"), at(text, 14, "learner")]
    assert "Input should be a valid integer" in got[0]
    assert "unknown learner 'randon'. Did you mean 'random'?" in got[2]


def test_a_name_from_a_disabled_plugin_module_says_it_is_disabled(tmp_path, monkeypatch):
    monkeypatch.setenv("HARNESS_DISABLE_PLUGINS", "svm")
    path = tmp_path / "suite.yaml"
    path.write_text(GOOD)
    pm = get_plugin_manager(refresh=True)
    try:
        with pytest.raises(SuiteError) as info:
            load_suite(path, plugins=pm)
    finally:
        monkeypatch.delenv("HARNESS_DISABLE_PLUGINS")
        get_plugin_manager(refresh=True)
    (problem,) = info.value.problems
    assert problem.startswith(f"{path}:{at(GOOD, 13, 'learner')}: ")
    assert "plugin module 'svm', which HARNESS_DISABLE_PLUGINS disables" in problem


def test_a_missing_suite_file_has_no_made_up_position(tmp_path):
    path = tmp_path / "nope.yaml"
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    (problem,) = info.value.problems
    assert problem.startswith(f"{path}: cannot read suite: ") and ":0:0" not in problem


FAKE_SITE = Path(__file__).resolve().parents[1] / "fakes" / "site"


@pytest.mark.slow
def test_harness_validate_and_run_print_every_problem_as_error_file_line_col_and_compute_nothing(tmp_path):
    """The CLI: one pass, ``error: FILE:LINE:COL: message`` on every line, exit 2, no optimizer call."""
    text = edit("goalset_chomp, params: {max_iterations: 10}", "fake_optimizer, params: {n_waypoint: 8}")
    text = edit("robot: panda", "robot: ur5", text)
    text = edit("straight_line_obstacle_cost]", "cost]", text)
    text = edit("{learner: random}", "{learner: random, variants: [vanilla]}", text)
    text = edit("test: {count: 2, seed: 2}", "test: {count: -1, seed: 2}", text)
    suite = tmp_path / "suite.yaml"
    suite.write_text(text)
    calls = tmp_path / "calls.log"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(FAKE_SITE), os.environ.get("PYTHONPATH", "")]),
           "HARNESS_FAKE_CALL_LOG": str(calls)}
    expected = [at(text, 2, "robot"), at(text, 3, "n_waypoint"), at(text, 6, "cost]"), at(text, 9, "count"),
                at(text, 14, "vanilla")]
    for command in (["validate", str(suite)],
                    ["run", str(suite), "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache")]):
        proc = subprocess.run([sys.executable, "-m", "harness", *command], env=env, capture_output=True, text=True,
                              timeout=300, cwd=tmp_path, check=False)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert all(ln.startswith("error: ") for ln in lines), proc.stderr
        where = [re.match(rf"error: {re.escape(str(suite))}:(\d+:\d+): ", ln) for ln in lines]
        assert all(where), proc.stderr
        assert [m.group(1) for m in where] == expected, proc.stderr
        assert "Did you mean 'n_waypoints'?" in lines[1]
    assert not calls.exists()  # no optimizer run was computed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["suite.yaml"]


def test_an_unusable_parameter_value_is_a_problem_at_its_line(tmp_path):
    """A right-named parameter with a value no run could use (each run would end in `error`) is
    caught by the plugin's own ``check_params`` (harness.api), at the parameter's line."""
    text = edit("params: {max_iterations: 10}", "params: {max_iterations: -1}")
    text = edit("plugins: [{plugin: minimal}]", "plugins: [{plugin: minimal, params: {clearance: 0}}]", text)
    found = problems(tmp_path, text)
    assert any(p.startswith(at(text, 3, "max_iterations")) and "max_iterations must be an integer" in p
               for p in found), found
    assert any(p.startswith(at(text, 5, "clearance")) and "clearance must be positive" in p for p in found), found
    # and the values are fine again once fixed
    assert load_suite(_write(tmp_path, GOOD), plugins=get_plugin_manager()).optimizer.params == {"max_iterations": 10}


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "good.yaml"
    path.write_text(text)
    return path
