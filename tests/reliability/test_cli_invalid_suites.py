"""Invalid suites through ``harness run`` (issue 10 case 1): every kind of problem is printed as
``FILE:LINE:COL: message``, the command exits 2, and nothing runs — no optimizer call, no output
or cache directory, nothing written next to the suite. ``harness validate`` has its own tests in
``tests/core/test_suite_validation.py``; these go through the command that would do the work."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # one `harness run` process (about 5 s of imports) per case

GOOD = """\
name: tiny
robot: panda
task: {goal_set: {yaw_samples: 4}}
optimizer: {plugin: fake_optimizer}
splits:
  train: {count: 2, seed: 1}
  test: {count: 2, seed: 2}
experiments:
  - {name: main, train: train, test: test}
methods:
  - {learner: random}
"""


def at(text: str, line: int, token: str) -> str:
    """``LINE:COL`` of ``token`` on 1-based ``line`` of ``text`` (columns are 1-based too)."""
    return f"{line}:{text.splitlines()[line - 1].index(token) + 1}"


def _edit(old: str, new: str) -> str:
    assert old in GOOD
    return GOOD.replace(old, new)


# (id, suite text, [(LINE:COL, message fragment), ...])
BROKEN_YAML = "name: x\nsplits: {train: [1, 2\n"
DUPLICATE = GOOD + "name: again\n"
PYTHON_TAG = _edit("name: tiny", "name: !!python/object/apply:os.system ['touch {marker}']")
UNKNOWN_KEY = _edit("{count: 2, seed: 1}", "{count: 2, seed: 1, colour: red}")
WRONG_TYPE = _edit("{count: 2, seed: 1}", "{count: many, seed: 1}")
OUT_OF_RANGE = _edit("yaw_samples: 4", "yaw_samples: 1000")
DERIVE_MISSING = _edit("test: {count: 2, seed: 2}", "test: {derive_from: nowhere, count: 2, seed: 2}")
EXPERIMENT_MISSING = _edit("test: test}", "test: holdout}")
CASES = [
    ("broken-yaml", BROKEN_YAML, [("3:1", "expected ',' or ']'")]),
    ("duplicate-key", DUPLICATE, [("12:1", "duplicate key 'name' (first defined on line 1)")]),
    ("python-tag", PYTHON_TAG, [(at(PYTHON_TAG, 1, "!!"), "python/object/apply")]),
    ("unknown-key", UNKNOWN_KEY, [(at(UNKNOWN_KEY, 6, "colour"), "unknown key 'colour'")]),
    ("wrong-type", WRONG_TYPE, [(at(WRONG_TYPE, 6, "count"), "splits.train.count: Input should be a valid integer")]),
    ("out-of-range", OUT_OF_RANGE,
     [(at(OUT_OF_RANGE, 3, "yaw_samples"), "task.goal_set.yaw_samples: Input should be less than or equal to 64")]),
    ("derive-from-missing-split", DERIVE_MISSING,
     [(at(DERIVE_MISSING, 7, "derive_from"), "split 'test' derives from 'nowhere', which is not a split")]),
    ("experiment-uses-missing-split", EXPERIMENT_MISSING,
     [(at(EXPERIMENT_MISSING, 9, "test: holdout"), "uses split 'holdout' as test, but the suite has no such split")]),
]

# Several schema problems in one file: all of them in one go, in file order.
SCHEMA_PROBLEMS = """\
name: many-problems
task: {goal_set: {yaw_samples: 0}}
optimizer: {plugin: fake_optimizer}
splits:
  train: {count: many, seed: 1, colour: red}
  test: {derive_from: nowhere, count: -3, seed: 2}
experiments:
  - {name: main, train: train, test: test}
"""
SCHEMA_EXPECTED = [
    (at(SCHEMA_PROBLEMS, 2, "yaw_samples"), "greater than or equal to 1"),
    (at(SCHEMA_PROBLEMS, 5, "count"), "splits.train.count: Input should be a valid integer"),
    (at(SCHEMA_PROBLEMS, 5, "colour"), "unknown key 'colour'"),
    (at(SCHEMA_PROBLEMS, 6, "derive_from"), "derives from 'nowhere'"),
    (at(SCHEMA_PROBLEMS, 6, "count"), "splits.test.count: Input should be greater than or equal to 1"),
]
# Several cross-reference problems (checked once the schema holds): all of them in one go.
REFERENCE_PROBLEMS = """\
name: bad-references
optimizer: {plugin: fake_optimiser}
splits:
  train: {count: 2, seed: 1}
experiments:
  - {name: main, train: train, validation: valid, test: holdout}
methods:
  - {learner: randon}
"""
REFERENCE_EXPECTED = [
    (at(REFERENCE_PROBLEMS, 2, "plugin"), "unknown optimizer 'fake_optimiser'"),
    (at(REFERENCE_PROBLEMS, 6, "validation"), "uses split 'valid' as validation"),
    (at(REFERENCE_PROBLEMS, 6, "test: holdout"), "uses split 'holdout' as test"),
    (at(REFERENCE_PROBLEMS, 8, "learner"), "unknown learner 'randon'"),
]


def _run_invalid(fake_plugins, tmp_path: Path, text: str) -> tuple[Path, subprocess.CompletedProcess]:
    """``harness run`` of ``text`` from a directory holding nothing but the suite."""
    work = tmp_path / "work"
    work.mkdir()
    suite = work / "suite.yaml"
    suite.write_text(text.replace("{marker}", str(tmp_path / "pwned")))
    proc = subprocess.run(
        [sys.executable, "-m", "harness", "run", str(suite), "--out", str(work / "out"), "--cache",
         str(work / "cache")],
        env={**os.environ, **fake_plugins.env}, cwd=work, stdin=subprocess.DEVNULL, capture_output=True,
        text=True, timeout=120, check=False)
    return suite, proc


def _assert_refused(suite: Path, proc: subprocess.CompletedProcess, expected, fake_plugins) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith((str(suite), f"error: {suite}"))]
    got = [ln.removeprefix("error: ") for ln in lines]
    assert len(got) == len(expected), proc.stderr  # every problem, each once
    for line, (where, fragment) in zip(got, expected):  # in file order
        assert line.startswith(f"{suite}:{where}: "), (line, where)
        assert fragment in line, (line, fragment)
    assert "Traceback" not in proc.stderr
    # nothing ran: no optimizer call, and the suite is still alone in its directory
    assert fake_plugins.calls() == 0
    assert sorted(p.name for p in suite.parent.iterdir()) == ["suite.yaml"]
    assert not (suite.parent.parent / "pwned").exists()


@pytest.mark.parametrize("text, expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_harness_run_refuses_an_invalid_suite_with_its_location_and_runs_nothing(
        fake_plugins, tmp_path, text, expected):
    suite, proc = _run_invalid(fake_plugins, tmp_path, text)
    _assert_refused(suite, proc, expected, fake_plugins)


@pytest.mark.parametrize("text, expected", [(SCHEMA_PROBLEMS, SCHEMA_EXPECTED),
                                            (REFERENCE_PROBLEMS, REFERENCE_EXPECTED)],
                         ids=["schema", "references"])
def test_harness_run_reports_every_problem_of_a_file_at_once(fake_plugins, tmp_path, text, expected):
    suite, proc = _run_invalid(fake_plugins, tmp_path, text)
    _assert_refused(suite, proc, expected, fake_plugins)


def _alias_bomb() -> str:
    """Nine levels of nine aliases: 9**10 (3.5e9) strings once expanded, 90 in the file."""
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]
    return "\n".join(lines) + "\n"


def test_harness_run_refuses_an_alias_bomb_within_a_second(fake_plugins, tmp_path, monkeypatch):
    """The real ``harness run`` command, in process so that the second is spent on the suite and not on
    importing the plugins (they are loaded before the clock starts); then once more as a process."""
    from click.testing import CliRunner

    from harness.cli import cli

    work = tmp_path / "work"
    work.mkdir()
    suite = work / "suite.yaml"
    suite.write_text(_alias_bomb())
    monkeypatch.chdir(work)
    monkeypatch.setattr(warnings, "formatwarning", warnings.formatwarning)  # the CLI replaces it
    args = ["run", str(suite), "--out", str(work / "out"), "--cache", str(work / "cache")]
    t0 = time.monotonic()
    result = CliRunner().invoke(cli, args)
    elapsed = time.monotonic() - t0
    assert result.exit_code == 2, result.output
    assert elapsed < 1.0
    assert f"{suite}:1:1: YAML expands to more than" in result.stderr and "aliases; refused" in result.stderr

    (tmp_path / "process").mkdir()
    suite, proc = _run_invalid(fake_plugins, tmp_path / "process", _alias_bomb())
    _assert_refused(suite, proc, [("1:1", "through aliases; refused")], fake_plugins)
