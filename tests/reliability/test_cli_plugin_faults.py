"""Plugins failing inside ``harness run`` (issue 10 case 2), on tiny suites with the fake optimizer.

* an optimizer raising in some runs: those runs are ``error`` with the traceback in runs.csv and in
  the store, the others finish, the leaderboard is written, exit 3;
* an optimizer returning NaN: ``diverged``; a method that chose such a run has it counted in
  ``failed_choices`` and scored as the situation's worst goal, never dropped from its mean — checked
  against numbers recomputed here from runs.csv;
* a learner raising in ``fit``: loud, nothing of the experience lost, only its own method failed
  (listed with its error and null scores), the other methods' leaderboard written, exit 3.

The faulty runs are known in advance: the fake optimizer picks them by a hash of the goal
(``harness_test_fakes.selected``), whatever the order the workers run them in.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fake_env import SITE

from harness.api import FAILED_STATUSES
from harness.report.leaderboard import validate_leaderboard
from harness.store import Store

pytestmark = pytest.mark.slow  # each module fixture is one `harness run` (about 10 s)

LEARNERS_SITE = Path(__file__).resolve().parent / "sites" / "fault_learners"
SUITE = """\
name: {name}
robot: panda
task: {{goal_set: {{yaw_samples: 6}}}}
optimizer: {{plugin: fake_optimizer, params: {params}}}
splits:
  train: {{count: 3, seed: 101}}
  test: {{count: 2, seed: 304}}  # both test situations have faulty goals
experiments: [{{name: main, train: train, test: test}}]
methods: {methods}
report: {{bootstrap: 50}}
"""
GOAL_METHODS = ["random_draw", "oracle", "shortest_distance", "linear_regression", "pick_failed"]  # each picks a goal


def _env(tmp: Path) -> dict:
    path = os.pathsep.join(p for p in (str(SITE), str(LEARNERS_SITE), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, "HARNESS_FAKE_CALL_LOG": str(tmp / "calls.log")}


def _calls(tmp: Path) -> int:
    log = tmp / "calls.log"
    return len(log.read_text().splitlines()) if log.exists() else 0


def _harness_run(tmp: Path, name: str, params: str, methods: list[dict], out: str = "out") -> subprocess.CompletedProcess:
    suite = tmp / f"{name}.yaml"
    suite.write_text(SUITE.format(name=name, params=params, methods=json.dumps(methods)))
    return subprocess.run(
        [sys.executable, "-m", "harness", "run", str(suite), "--out", str(tmp / out), "--cache",
         str(tmp / "cache"), "--workers", "2"],
        env=_env(tmp), stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=600, check=False)


def _fault_run(tmp_path_factory, fault: str, fraction: float):
    tmp = tmp_path_factory.mktemp(fault)
    proc = _harness_run(tmp, f"fault-{fault}", f"{{fault: {fault}, fault_fraction: {fraction}}}",
                        [{"learner": m} for m in GOAL_METHODS])
    runs = pd.read_csv(tmp / "out" / "runs.csv") if (tmp / "out" / "runs.csv").exists() else None
    return tmp, proc, runs


@pytest.fixture(scope="module")
def raise_run(tmp_path_factory):
    return _fault_run(tmp_path_factory, "raise", 0.3)


@pytest.fixture(scope="module")
def nan_run(tmp_path_factory):
    return _fault_run(tmp_path_factory, "nan", 0.4)


def _selected(runs: pd.DataFrame, fraction: float) -> pd.Series:
    """Which runs the fake optimizer was told to break (by goal hash)."""
    sys.path.insert(0, str(SITE))
    try:
        import harness_test_fakes as fakes
    finally:
        sys.path.remove(str(SITE))
    return runs["goal_q"].map(lambda q: fakes.selected(json.loads(q), fraction))


def test_an_optimizer_raising_marks_those_runs_error_with_the_traceback_and_the_rest_finish(raise_run):
    tmp, proc, runs = raise_run
    assert proc.returncode == 3, proc.stderr
    bad = _selected(runs, 0.3)
    assert 0 < bad.sum() < len(runs)
    assert (runs["status"] == "error").eq(bad).all()
    assert runs.loc[~bad, "status"].eq("converged").all()  # the rest finished
    failed = runs[bad]
    for text in failed["error"]:
        assert text.startswith("Traceback (most recent call last):")
        assert "harness_test_fakes.py" in text and "RuntimeError: injected fault in solve" in text
    assert runs.loc[~bad, "error"].isna().all()
    with Store.open(tmp / "cache") as store:  # the traceback is in the store, not only in the CSV
        for key, text in zip(failed["run_key"], failed["error"]):
            row = store.get(key)
            assert row["status"] == "error" and row["error"] == text and row["artifact"] == ""
    board = json.loads((tmp / "out" / "leaderboard.json").read_text())
    validate_leaderboard(board)
    assert board["dataset"]["failures"] == {"error": int(bad.sum())}
    (exp,) = board["experiments"]
    assert {r["method"] for r in exp["rows"]} == set(GOAL_METHODS) and len(exp["rows"]) == len(GOAL_METHODS) + 1
    assert all(r["n_test_situations"] == 2 for r in exp["rows"])
    assert (tmp / "out" / "report.html").is_file()
    assert f"failures: error {int(bad.sum())}" in proc.stderr


def _expected_choices(runs: pd.DataFrame, choices: pd.DataFrame) -> pd.DataFrame:
    """Each choice scored from runs.csv alone: a failed run counts as the situation's worst goal."""
    test = runs[runs["split"] == "test"].copy()
    test["ok"] = ~test["status"].isin(list(FAILED_STATUSES)) & np.isfinite(test["cost"])
    per = test[test["ok"]].groupby("situation_id")["cost"].agg(["min", "max"])
    picked = choices.merge(test[["situation_id", "yaw_index", "cost", "status", "ok"]], how="left",
                           left_on=["situation_id", "chosen_yaw_index"], right_on=["situation_id", "yaw_index"],
                           validate="many_to_one", suffixes=("_choice", "_run"))
    assert picked["yaw_index"].notna().all()  # every choice is a goal of its situation
    picked = picked.join(per, on="situation_id")
    scored = np.where(picked["ok"], picked["cost"], picked["max"])
    picked["expected_loss"] = 100.0 * (scored - picked["min"]) / picked["min"]
    return picked


def test_an_optimizer_returning_nan_is_diverged_and_a_failed_choice_is_counted_never_dropped(nan_run):
    tmp, proc, runs = nan_run
    assert proc.returncode == 3, proc.stderr
    bad = _selected(runs, 0.4)
    assert 0 < bad.sum() < len(runs)
    assert (runs["status"] == "diverged").eq(bad).all() and runs.loc[bad, "cost"].isna().all()
    assert runs.loc[~bad, "status"].eq("converged").all()
    test = runs[runs["split"] == "test"]
    n_test = test["situation_id"].nunique()
    with_failure = set(test.loc[test["status"] == "diverged", "situation_id"])
    assert with_failure  # the suite's seeds give a test situation with a diverged goal

    picked = _expected_choices(runs, pd.read_csv(tmp / "out" / "choices.csv"))
    assert (picked["failed"].astype(bool) == ~picked["ok"].astype(bool)).all()
    np.testing.assert_allclose(picked["loss_over_min_pct"], picked["expected_loss"], rtol=1e-9)

    board = json.loads((tmp / "out" / "leaderboard.json").read_text())
    validate_leaderboard(board)
    assert board["dataset"]["failures"] == {"diverged": int(bad.sum())}
    rows = {(r["method"], r["variant"] or ""): r for r in board["experiments"][0]["rows"]}
    assert {m for m, _ in rows} == set(GOAL_METHODS) and len(rows) == len(GOAL_METHODS) + 1  # 2 variants
    picked["variant"] = picked["variant"].fillna("")
    for (method, variant), row in rows.items():
        mine = picked[(picked["method"] == method) & (picked["variant"] == variant)]
        assert len(mine) == n_test, method
        assert row["failed_choices"] == int((~mine["ok"].astype(bool)).sum()), method
        assert row["n_test_situations"] == n_test and row["excluded_situations"] == 0, method
        assert row["loss_over_min_pct"]["mean"] == pytest.approx(mine["expected_loss"].mean(), abs=2e-6), method
    # the adversarial learner took a diverged run wherever there was one: each is in its mean as the worst goal
    assert rows[("pick_failed", "")]["failed_choices"] == len(with_failure) == n_test
    assert rows[("oracle", "")]["failed_choices"] == 0 and rows[("oracle", "")]["loss_over_min_pct"]["mean"] == 0.0


LEARNER_METHODS = [{"learner": "random"}, {"learner": "raise_in_fit"}, {"learner": "oracle"}]


@pytest.fixture(scope="module")
def learner_fault_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("learner")
    return tmp, _harness_run(tmp, "learner-fault", "{}", LEARNER_METHODS)


def test_a_learner_raising_in_fit_is_loud_and_loses_no_optimizer_run(learner_fault_run):
    tmp, proc = learner_fault_run
    assert proc.returncode != 0
    assert "RuntimeError: injected learner fault in fit" in proc.stderr
    assert "raise_in_fit" in proc.stderr  # the message names the learner
    computed = _calls(tmp)
    assert computed > 0
    with Store.open(tmp / "cache") as store:
        assert len(store) == computed  # every optimizer run made it to the store
    # the same suite without the faulty learner: every optimizer run comes from the cache
    (tmp / "calls.log").unlink()
    again = _harness_run(tmp, "learner-fault", "{}", [m for m in LEARNER_METHODS if m["learner"] != "raise_in_fit"],
                         out="out-again")
    assert again.returncode == 0, again.stderr
    assert _calls(tmp) == 0
    dataset = json.loads((tmp / "out-again" / "leaderboard.json").read_text())["dataset"]
    # the optimizer calls were the experience plus the noise floor's re-solves, both cached
    noise = dataset["noise_floor_pct"]
    assert dataset["optimizer_runs"] == 0
    assert dataset["cached_runs"] + noise["n"] + noise["failed"] == computed


def test_a_learner_raising_in_fit_fails_only_its_method(learner_fault_run):
    tmp, proc = learner_fault_run
    assert proc.returncode == 3, proc.stderr
    board = json.loads((tmp / "out" / "leaderboard.json").read_text())
    rows = {r["method"]: r for r in board["experiments"][0]["rows"]}
    assert {"random", "oracle", "raise_in_fit"} <= set(rows)
    assert rows["oracle"]["loss_over_min_pct"]["mean"] == 0.0
    # the failed method is listed with its error and no scores, never with made-up numbers
    assert "injected learner fault in fit" in rows["raise_in_fit"]["error"]
    assert rows["raise_in_fit"]["loss_over_min_pct"]["mean"] is None
    assert rows["raise_in_fit"]["n_test_situations"] == 0
    assert "injected learner fault in fit" in proc.stderr
