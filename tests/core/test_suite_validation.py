"""Bad suites are refused with FILE:LINE:COL, exit 2, and nothing runs (issue 2, issue 10 case 1)."""

import re
import textwrap
import time

import pytest

from harness.errors import SuiteError
from harness.plugins import PluginManager
from harness.suite import load_suite

from tests.helpers import run_harness

GOOD = textwrap.dedent(
    """\
    name: tiny
    splits:
      train: {count: 2, seed: 1}
      test: {count: 2, seed: 2}
    experiments:
      - {name: main, train: train, test: test}
    methods:
      - {learner: svm, variants: [vanilla]}
    """
)


def write(tmp_path, text, name="suite.yaml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def problems_of(path, plugins=None):
    with pytest.raises(SuiteError) as info:
        load_suite(path, plugins=plugins)
    return info.value.problems


def test_good_suite_loads(tmp_path):
    suite = load_suite(write(tmp_path, GOOD))
    assert suite.name == "tiny"
    assert suite.splits["train"].count == 2
    assert suite.used_splits() == ["train", "test"]


def test_broken_yaml_names_line_and_column(tmp_path):
    p = write(tmp_path, "name: x\nsplits: {train: [1, 2\n")
    (problem,) = problems_of(p)
    assert re.match(rf"{re.escape(str(p))}:3:1: ", problem), problem


def test_duplicate_key_is_rejected_at_its_line(tmp_path):
    p = write(tmp_path, GOOD + "name: again\n")
    (problem,) = problems_of(p)
    assert problem.startswith(f"{p}:9:1: ") and "duplicate key 'name'" in problem
    assert "first defined on line 1" in problem


def test_python_tag_is_refused_and_never_executed(tmp_path):
    marker = tmp_path / "pwned"
    p = write(tmp_path, f"name: !!python/object/apply:os.system ['touch {marker}']\n")
    (problem,) = problems_of(p)
    assert problem.startswith(f"{p}:1:7: ")
    assert "python/object/apply" in problem
    assert not marker.exists()


def test_unknown_key_points_at_the_key(tmp_path):
    p = write(tmp_path, GOOD.replace("  train: {count: 2, seed: 1}", "  train: {count: 2, seed: 1, colour: red}"))
    (problem,) = problems_of(p)
    assert problem.startswith(f"{p}:3:30: ") and "unknown key 'colour'" in problem


def test_wrong_type_and_out_of_range_are_all_reported_at_once(tmp_path):
    text = GOOD.replace("{count: 2, seed: 1}", "{count: many, seed: 1}").replace(
        "{count: 2, seed: 2}", "{count: -3, seed: 2}"
    )
    p = write(tmp_path, text)
    problems = problems_of(p)
    assert len(problems) == 2
    assert problems[0].startswith(f"{p}:3:") and "splits.train.count" in problems[0]
    assert problems[1].startswith(f"{p}:4:") and "greater than or equal to 1" in problems[1]


def test_experiment_using_a_missing_split(tmp_path):
    p = write(tmp_path, GOOD.replace("test: test}", "test: holdout}"))
    (problem,) = problems_of(p)
    assert problem.startswith(f"{p}:6:") and "'holdout'" in problem and "splits: train, test" in problem


def test_derived_split_inherits_and_overrides(tmp_path):
    text = GOOD.replace(
        "  test: {count: 2, seed: 2}",
        "  test:\n    derive_from: train\n    seed: 2\n    target: {x: [0.6, 0.7]}",
    )
    suite = load_suite(write(tmp_path, text))
    assert suite.splits["test"].count == 2  # inherited
    assert suite.splits["test"].target.x == (0.6, 0.7)  # overridden
    assert suite.splits["test"].target.y == suite.splits["train"].target.y  # default kept


def test_derive_from_missing_split_and_cycles(tmp_path):
    text = GOOD.replace("  test: {count: 2, seed: 2}", "  test: {derive_from: nowhere, count: 2, seed: 2}")
    (problem,) = problems_of(write(tmp_path, text))
    assert ":4:" in problem and "'nowhere'" in problem
    text = GOOD.replace("  train: {count: 2, seed: 1}", "  train: {derive_from: test, count: 2, seed: 1}").replace(
        "  test: {count: 2, seed: 2}", "  test: {derive_from: train, count: 2, seed: 2}"
    )
    problems = problems_of(write(tmp_path, text, "cycle.yaml"))
    assert any("derives from itself" in p for p in problems)


def test_empty_range_is_reported(tmp_path):
    text = GOOD.replace("{count: 2, seed: 1}", "{count: 2, seed: 1, target: {x: [0.7, 0.5]}}")
    (problem,) = problems_of(write(tmp_path, text))
    assert ":3:" in problem and "empty range" in problem


def test_alias_bomb_is_refused_quickly(tmp_path):
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 10):
        lines.append(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]")
    p = write(tmp_path, "\n".join(lines) + "\n")
    t0 = time.monotonic()
    (problem,) = problems_of(p)
    assert time.monotonic() - t0 < 1.0
    assert "aliases" in problem and problem.startswith(f"{p}:1:1")


def test_unknown_plugin_lists_known_and_suggests_closest(tmp_path):
    from harness import hookimpl
    from harness.api import Feature, Learner, Optimizer

    class AFeature(Feature):
        columns = ("start_goal_distance",)

    class Fake:
        @hookimpl
        def harness_register_learners(self, register):
            register("svm", Learner)
            register("ioc", Learner)

        @hookimpl
        def harness_register_optimizers(self, register):
            register("goalset_chomp", Optimizer)

        @hookimpl
        def harness_register_features(self, register):
            register("minimal", AFeature)

    pm = PluginManager()
    pm.register_module(Fake(), name="fake")
    (problem,) = problems_of(write(tmp_path, GOOD.replace("learner: svm", "learner: svn")), plugins=pm)
    assert problem.startswith(f"{tmp_path / 'suite.yaml'}:8:6: ")
    assert "unknown learner 'svn'" in problem and "Did you mean 'svm'?" in problem
    assert "Known learners: ioc, svm" in problem


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("name: x\nsplits: {train: [1, 2\n", ":3:1:"),
        (GOOD + "name: again\n", ":9:1: duplicate key"),
        ("name: !!python/object/apply:os.getcwd []\n", ":1:7:"),
        (GOOD.replace("methods:", "method:"), ":7:1: method: unknown key"),
    ],
)
def test_cli_validate_exits_2_with_location(tmp_path, text, fragment):
    p = write(tmp_path, text)
    result = run_harness("validate", p)
    assert result.returncode == 2, result.stderr
    assert f"{p}{fragment}" in result.stderr


def test_cli_missing_file_exits_2(tmp_path):
    result = run_harness("validate", tmp_path / "nope.yaml")
    assert result.returncode == 2
    assert "nope.yaml" in result.stderr and "cannot read" in result.stderr


def test_cli_run_refuses_invalid_suite_before_running_anything(tmp_path):
    p = write(tmp_path, GOOD.replace("{count: 2, seed: 1}", "{count: 0, seed: 1}"))
    out = tmp_path / "out"
    result = run_harness("run", p, "--out", out, "--cache", tmp_path / "cache")
    assert result.returncode == 2
    assert f"{p}:3:" in result.stderr
    assert not out.exists() and not (tmp_path / "cache").exists()


def test_schema_command_prints_json_schema():
    import json

    result = run_harness("schema")
    assert result.returncode == 0
    schema = json.loads(result.stdout)
    assert "splits" in schema["properties"] and "experiments" in schema["required"]
