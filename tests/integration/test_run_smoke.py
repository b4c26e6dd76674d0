"""`harness run scenarios/smoke.yaml` end to end: every output of docs/design.md §6, every method, compare."""

import json

import pandas as pd
import pytest

from tests.helpers import REPO, run_harness

LEARNERS = ["svm", "ioc", "linear_regression", "gaussian_process", "neural_net", "ranking"]
BASELINES = ["random", "nearest_neighbour", "nearest_neighbour_goal", "oracle", "shortest_distance",
             "cheapest_straight_line"]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("smoke")
    result = run_harness("run", REPO / "scenarios" / "smoke.yaml", "--out", root / "out", "--cache", root / "cache",
                         timeout=900)
    assert result.returncode == 0, result.stderr
    return root, result


pytestmark = pytest.mark.slow


def test_every_output_file_is_written(smoke_run):
    out = smoke_run[0] / "out"
    for name in ("leaderboard.json", "leaderboard.md", "leaderboard.csv", "runs.csv", "choices.csv",
                 "features.csv", "report.html", "ompl.log"):
        assert (out / name).stat().st_size > 0, name
    assert {p.name for p in (out / "figures").glob("*.png")} >= {"fig9_left.png", "fig4_polar.png"}


def test_leaderboard_has_every_learner_variant_and_baseline(smoke_run):
    from harness.report.leaderboard import validate_leaderboard

    board = json.loads((smoke_run[0] / "out" / "leaderboard.json").read_text())
    validate_leaderboard(board)
    rows = board["experiments"][0]["rows"]
    got = {(r["method"], r["variant"]) for r in rows}
    expected = {(m, v) for m in LEARNERS for v in ("vanilla", "data_efficient")} | {(b, None) for b in BASELINES}
    assert got == expected
    oracle = next(r for r in rows if r["method"] == "oracle")
    assert oracle["loss_over_min_pct"]["mean"] == 0.0 and oracle["best_goal_rate"] == 1.0
    assert board["dataset"]["situations"] == {"train": 6, "validation": 3, "test": 4}
    assert board["dataset"]["optimizer_runs"] > 0


def test_tables_are_consistent(smoke_run):
    out = smoke_run[0] / "out"
    runs = pd.read_csv(out / "runs.csv")
    features = pd.read_csv(out / "features.csv")
    choices = pd.read_csv(out / "choices.csv")
    straight = runs[runs["init"] == "straight_line"]
    # one optimizer run per (situation, goal), one feature row per (situation, goal)
    assert not straight.duplicated(["situation_id", "yaw_index"]).any()
    assert set(map(tuple, features[["situation_id", "yaw_index"]].values)) == set(
        map(tuple, straight[["situation_id", "yaw_index"]].values))
    # every method chose once per test situation
    assert (choices.groupby(["method", "variant"], dropna=False).size() == 4).all()


def test_rerun_is_served_from_the_cache_and_gives_the_same_leaderboard(smoke_run):
    root, _ = smoke_run
    again = run_harness("run", REPO / "scenarios" / "smoke.yaml", "--out", root / "again", "--cache",
                        root / "cache", "--executor", "serial", timeout=900)
    assert again.returncode == 0, again.stderr
    first = json.loads((root / "out" / "leaderboard.json").read_text())
    second = json.loads((root / "again" / "leaderboard.json").read_text())
    assert second["dataset"]["optimizer_runs"] == 0
    assert second["dataset"]["cached_runs"] == first["dataset"]["optimizer_runs"] + first["dataset"]["cached_runs"]
    strip = lambda board: [{k: v for k, v in r.items() if k not in ("fit_s", "choose_ms")}  # noqa: E731
                           for e in board["experiments"] for r in e["rows"]]
    assert strip(first) == strip(second)
    same = run_harness("compare", root / "out" / "leaderboard.json", root / "again" / "leaderboard.json")
    assert same.returncode == 0, same.stdout + same.stderr
