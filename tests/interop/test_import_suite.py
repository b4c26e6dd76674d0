"""`harness import robometrics FILE --out DIR` builds a suite of fixed situations (issue 18 item 2): a
small real run exported and imported again validates, holds the run's situations and goal sets bit for
bit, and runs from the original run's cache without computing one optimizer run."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
import yaml

from harness.interop.imported_suite import DEFAULT_METHODS, choose_sets
from tests.helpers import REPO, leaderboard_results, run_harness, write_suite

slow = pytest.mark.slow  # one small real run (about 20 s on 2 cores) and one run from its cache

TINY = textwrap.dedent("""\
    name: tiny-interop
    robot: panda
    task:
      goal_set: {yaw_samples: 4, min_goals: 2}
    optimizer:
      plugin: goalset_chomp
      params: {n_waypoints: 16, max_iterations: 20}
    splits:
      train: {count: 2, seed: 11}
      validation: {count: 1, seed: 12}
      test: {count: 1, seed: 13}
    experiments:
      - {name: main, train: train, validation: validation, test: test}
    report: {figures: false, render: false, bootstrap: 50}
    """) + yaml.safe_dump({"methods": DEFAULT_METHODS}, sort_keys=False)  # the imported suite's methods


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("import-suite")
    suite, out, cache = write_suite(root, TINY), root / "out", root / "cache"
    result = run_harness("run", suite, "--out", out, "--cache", cache, "--executor", "serial", timeout=900)
    assert result.returncode in (0, 3), result.stderr[-3000:]
    return suite, out, cache


@pytest.fixture(scope="module")
def imported(tiny_run, tmp_path_factory):
    _, out, _ = tiny_run
    root = tmp_path_factory.mktemp("imported")
    problems = root / "tiny.yaml"
    assert run_harness("export", "robometrics", out, "--out", problems).returncode == 0
    result = run_harness("import", "robometrics", problems, "--yaw-samples", 4, "--out", root / "suite")
    assert result.returncode == 0, result.stderr
    assert "problem sets: train 'train', validation 'validation', test 'test'" in result.stdout
    return root / "suite"


@slow
def test_the_imported_suite_validates_and_holds_the_runs_situations_and_goal_sets(tiny_run, imported):
    from harness.suite import load_suite
    from harness.world.robot import load_robot
    from harness.worlds import build_worlds

    result = run_harness("validate", imported / "suite.yaml")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "3 splits (4 situations)" in result.stdout
    suite_path, _, cache = tiny_run
    robot = load_robot("panda")
    original = build_worlds(load_suite(suite_path), robot, cache)  # from the run's goal-set cache
    suite = load_suite(imported / "suite.yaml")
    assert all(suite.splits[s].fixed for s in ("train", "validation", "test"))
    back = build_worlds(suite, robot, None)  # no cache: the file alone
    assert list(back) == list(original)
    for split in original:
        assert len(back[split]) == len(original[split])
        for w, o in zip(back[split], original[split]):
            assert w.situation == o.situation and w.situation.key() == o.situation.key()
            assert [(g.yaw_index, g.yaw) for g in w.goal_set.goals] == [(g.yaw_index, g.yaw) for g in o.goal_set.goals]
            for g, h in zip(w.goal_set.goals, o.goal_set.goals):
                np.testing.assert_array_equal(g.q, h.q)
            assert np.array_equal(w.goal_set.free, o.goal_set.free)


@slow
def test_the_imported_suite_runs_from_the_original_cache_without_an_optimizer_run(tiny_run, imported, tmp_path):
    from harness.store import Store

    _, out, cache = tiny_run
    doc = yaml.safe_load((imported / "suite.yaml").read_text())
    tiny = yaml.safe_load(TINY)
    doc.update(optimizer=tiny["optimizer"], report=tiny["report"])  # the original's optimizer settings
    (imported / "suite.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    with Store.open(cache) as store:
        before = len(store)
    result = run_harness("run", imported / "suite.yaml", "--out", tmp_path / "out", "--cache", cache,
                         "--executor", "serial", timeout=900)
    assert result.returncode in (0, 3), result.stderr[-3000:]
    with Store.open(cache) as store:
        assert len(store) == before  # nothing computed: not the experience, the noise floor or a warm start
    board = json.loads((tmp_path / "out" / "leaderboard.json").read_text())
    original = json.loads((out / "leaderboard.json").read_text())
    assert board["dataset"]["optimizer_runs"] == 0
    assert board["dataset"]["cached_runs"] == original["dataset"]["optimizer_runs"] + original["dataset"]["cached_runs"]
    assert leaderboard_results(board) == leaderboard_results(original)


@slow
def test_problem_sets_are_chosen_or_must_be_named(tiny_run, tmp_path):
    _, out, _ = tiny_run
    problems = tmp_path / "p.yaml"
    assert run_harness("export", "robometrics", out, "--out", problems, "--split", "test").returncode == 0
    result = run_harness("import", "robometrics", problems, "--yaw-samples", 4, "--out", tmp_path / "s")
    assert result.returncode == 2 and "name the training and test sets with --train and --test" in result.stderr
    result = run_harness("import", "robometrics", problems, "--yaw-samples", 4, "--out", tmp_path / "s",
                         "--train", "test", "--test", "test")
    assert result.returncode == 0, result.stderr
    assert run_harness("validate", tmp_path / "s" / "suite.yaml").returncode == 0


def test_choose_sets():
    assert choose_sets(["a", "b"], None, None, None) == ("a", None, "b")
    assert choose_sets(["a", "b", "c"], None, None, None) == ("a", "b", "c")
    assert choose_sets(["a", "b", "c", "d"], None, None, None) == ("a", None, "d")
    assert choose_sets(["a", "b", "c"], "b", None, "a") == ("b", None, "a")
    from harness.errors import BadInputError

    with pytest.raises(BadInputError, match="--test 'x': the file has no such problem set; it has a, b"):
        choose_sets(["a", "b"], None, None, "x")


def test_the_default_methods_are_the_quickstarts():
    quickstart = yaml.safe_load((REPO / "scenarios" / "quickstart.yaml").read_text())
    assert DEFAULT_METHODS == quickstart["methods"]
