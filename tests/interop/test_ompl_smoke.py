"""OMPL's own parser on a real smoke-run log (issue 18 item 1): the script the ``ompl`` wheel installs
reads ``ompl.log`` with exit 0, and its ``bestPlannerConfigs`` views, ``status`` enum and progress
table hold what the harness measured. Skips with a reason without the ``interop`` extra."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess

import pandas as pd
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.extra]  # uses the shared smoke run; needs the interop extra


@pytest.fixture(scope="module")
def database(smoke_run, tmp_path_factory):
    script = shutil.which("ompl_benchmark_statistics")
    if script is None:
        pytest.skip("ompl_benchmark_statistics is not installed (pip install -e '.[interop]')")
    out, _ = smoke_run
    db = tmp_path_factory.mktemp("ompl") / "smoke.db"
    result = subprocess.run([script, str(out / "ompl.log"), "-d", str(db)], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return sqlite3.connect(db), out


def test_best_planner_views_rank_every_method(database):
    con, out = database
    choices = pd.read_csv(out / "choices.csv")
    labels = {m if pd.isna(v) or v == "" else f"{m} ({v})" for m, v in zip(choices["method"], choices["variant"])}
    rows = con.execute("SELECT p.name, b.avg_solved, b.avg_total_time FROM bestPlannerConfigs b "
                       "JOIN plannerConfigs p ON p.id = b.plannerid").fetchall()
    assert {r[0] for r in rows} == labels and len(labels) == 18
    for name, solved, total_time in rows:
        assert 0.0 <= solved <= 1.0
        assert total_time is not None and total_time > 0, name  # real times, nearest_neighbour included
    per_exp = con.execute("SELECT COUNT(*) FROM bestPlannerConfigsPerExperiment").fetchone()[0]
    assert per_exp == 18
    assert con.execute("SELECT name FROM experiments").fetchall() == [("smoke/main",)]


def test_status_enum_and_progress_tables(database):
    con, out = database
    statuses = dict(con.execute("SELECT value, description FROM enums WHERE name = 'status'").fetchall())
    used = {statuses[v] for (v,) in con.execute("SELECT DISTINCT status FROM runs WHERE status IS NOT NULL")}
    choices = pd.read_csv(out / "choices.csv")
    assert used == set(choices.loc[~choices["excluded"], "status"].astype(str))
    # the Progress tab: cost per iteration of each chosen run, iteration 0 at time 0
    n, runs_with = con.execute("SELECT COUNT(*), COUNT(DISTINCT runid) FROM progress").fetchone()
    assert n > 18 * 4 and runs_with >= 18 * 4 * 0.9
    first = con.execute("SELECT MIN(time), MIN(iteration) FROM progress GROUP BY runid").fetchall()
    assert set(first) == {(0.0, 0)}
