"""``harness compare``: direction-aware, tolerance-aware regression tracking (issue 8 item 3).

Exercised through click's CliRunner on the real command: 0 nothing regressed, 1 a regression,
2 unreadable or non-leaderboard input.
"""

from __future__ import annotations

import copy
import json

import pytest
from click.testing import CliRunner

from harness.report.compare import (
    DEFAULT_TOLERANCES,
    Tolerance,
    compare_command,
    compare_leaderboards,
    parse_tolerance,
)
from harness.report.leaderboard import validate_leaderboard


def row(method, variant, mean, best=0.4, cf=0.95, median=None):
    return {"method": method, "variant": variant,
            "loss_over_min_pct": {"mean": mean, "median": mean / 2 if median is None else median,
                                  "ci95": [0.8 * mean, 1.2 * mean]},
            "best_goal_rate": best, "collision_free_rate": cf, "n_test_situations": 108,
            "hyperparameters": {}, "fit_s": 0.4, "choose_ms": 0.2, "failed_choices": 0}


@pytest.fixture
def base():
    board = {
        "schema": 1, "suite": "fig9-main", "harness_version": "0.1.0", "git": "abc1234",
        "created": "2024-05-01T12:00:00Z",
        "dataset": {"situations": {"train": 90, "validation": 30, "test": 108}, "optimizer_runs": 2531,
                    "cached_runs": 0, "wall_s": 61.2},
        "experiments": [{"name": "main", "rows": [
            row("ioc", "data_efficient", 7.9), row("ioc", "vanilla", 12.0), row("random", None, 60.0, best=0.1)]}],
    }
    validate_leaderboard(board)
    return board


def run(tmp_path, base, new, *args):
    (tmp_path / "base.json").write_text(json.dumps(base))
    (tmp_path / "new.json").write_text(json.dumps(new) if not isinstance(new, str) else new)
    return CliRunner().invoke(compare_command, [str(tmp_path / "base.json"), str(tmp_path / "new.json"), *args])


def edit(board, method, variant, path, value):
    new = copy.deepcopy(board)
    for r in new["experiments"][0]["rows"]:
        if (r["method"], r["variant"]) == (method, variant):
            target = r
            for p in path[:-1]:
                target = target[p]
            target[path[-1]] = value
    return new


def test_a_leaderboard_against_itself_exits_0(tmp_path, base):
    res = run(tmp_path, base, base)
    assert res.exit_code == 0, res.output
    assert "nothing regressed" in res.output


def test_written_leaderboard_against_itself_exits_0(tmp_path, main_experiment, dataset):
    from harness.report.leaderboard import build_leaderboard

    board = build_leaderboard("synthetic", [main_experiment], dataset, n_boot=100, seed=0)
    assert run(tmp_path, board, board).exit_code == 0


def test_loss_worse_beyond_tolerance_exits_1(tmp_path, base):
    new = edit(base, "ioc", "data_efficient", ("loss_over_min_pct", "mean"), 7.9 + 2.5)
    res = run(tmp_path, base, new)
    assert res.exit_code == 1, res.output
    assert "REGRESSION" in res.output and "main: ioc (data_efficient)" in res.output
    assert "7.9 -> 10.4" in res.output


def test_within_tolerance_and_improvements_exit_0(tmp_path, base):
    new = edit(base, "ioc", "data_efficient", ("loss_over_min_pct", "mean"), 7.9 + 1.5)  # < 2 points
    new = edit(new, "ioc", "vanilla", ("loss_over_min_pct", "mean"), 6.0)  # better: listed, never fails
    res = run(tmp_path, base, new)
    assert res.exit_code == 0, res.output
    assert "Better:" in res.output and "ioc (vanilla)" in res.output


def test_directions_rates_higher_is_better(tmp_path, base):
    assert run(tmp_path, base, edit(base, "ioc", "vanilla", ("best_goal_rate",), 0.3)).exit_code == 1
    assert run(tmp_path, base, edit(base, "ioc", "vanilla", ("best_goal_rate",), 0.9)).exit_code == 0
    assert run(tmp_path, base, edit(base, "ioc", "vanilla", ("collision_free_rate",), 0.85)).exit_code == 1
    assert run(tmp_path, base, edit(base, "ioc", "vanilla", ("collision_free_rate",), 0.92)).exit_code == 0
    # lower loss is better: a big drop is an improvement, not a regression
    assert run(tmp_path, base, edit(base, "random", None, ("loss_over_min_pct", "mean"), 10.0)).exit_code == 0
    assert run(tmp_path, base, edit(base, "random", None, ("loss_over_min_pct", "median"), 40.0)).exit_code == 1


def test_tolerance_option_absolute_and_relative(tmp_path, base):
    new = edit(base, "random", None, ("loss_over_min_pct", "mean"), 63.0)  # +3 points, +5 %
    assert run(tmp_path, base, new).exit_code == 1
    assert run(tmp_path, base, new, "--tolerance", "loss_mean=3.5").exit_code == 0
    assert run(tmp_path, base, new, "--tolerance", "loss_mean=10%").exit_code == 0
    assert run(tmp_path, base, new, "--tolerance", "loss_over_min_pct.mean=4%").exit_code == 1
    tight = run(tmp_path, base, base, "--tolerance", "best_goal_rate=0")
    assert tight.exit_code == 0


def test_vanished_rows_regress_and_appeared_rows_do_not(tmp_path, base):
    gone = copy.deepcopy(base)
    gone["experiments"][0]["rows"] = gone["experiments"][0]["rows"][:2]
    res = run(tmp_path, base, gone)
    assert res.exit_code == 1 and "Vanished rows" in res.output and "main: random" in res.output
    res = run(tmp_path, gone, base)
    assert res.exit_code == 0 and "Appeared rows" in res.output
    # a metric that became unavailable is a regression too
    assert run(tmp_path, base, edit(base, "ioc", "vanilla", ("loss_over_min_pct", "mean"), None)).exit_code == 1


@pytest.mark.parametrize("garbage", ["", "not json {", "[1, 2, 3]", '{"schema": 1}', '{"hello": "world"}',
                                     '{"schema": 7, "suite": "x"}'])
def test_garbage_input_exits_2(tmp_path, base, garbage):
    res = run(tmp_path, base, garbage)
    assert res.exit_code == 2, res.output
    assert "error:" in res.output


def test_missing_file_and_bad_tolerance_exit_2(tmp_path, base):
    (tmp_path / "base.json").write_text(json.dumps(base))
    res = CliRunner().invoke(compare_command, [str(tmp_path / "base.json"), str(tmp_path / "nope.json")])
    assert res.exit_code == 2 and "cannot read" in res.output
    for bad in ("loss_mean", "speed=3", "loss_mean=fast", "loss_mean=-1"):
        assert run(tmp_path, base, base, "--tolerance", bad).exit_code == 2, bad


def test_formats(tmp_path, base):
    new = edit(base, "ioc", "data_efficient", ("loss_over_min_pct", "mean"), 20.0)
    res = run(tmp_path, base, new, "--format", "json")
    assert res.exit_code == 1
    out = json.loads(res.output)
    assert out["regressed"] is True
    (worse,) = out["worse"]
    assert (worse["method"], worse["variant"], worse["metric"]) == ("ioc", "data_efficient", "loss_mean")
    assert worse["delta"] == pytest.approx(12.1)
    md = run(tmp_path, base, new, "--format", "md")
    assert md.exit_code == 1 and md.output.startswith("## Leaderboard comparison") and "`main: ioc" in md.output


def test_compare_leaderboards_api_and_defaults(base):
    assert DEFAULT_TOLERANCES["loss_mean"] == Tolerance(2.0)
    assert DEFAULT_TOLERANCES["best_goal_rate"] == Tolerance(0.05)
    assert parse_tolerance("loss_median=5%") == ("loss_median", Tolerance(0.05, relative=True))
    report = compare_leaderboards(base, base, {})
    assert not report.regressed and report.exit_code == 0 and not report.appeared and not report.vanished
    assert {c.verdict for c in report.changes} == {"within"}
    other = copy.deepcopy(base)
    other["experiments"][0]["rows"][0]["n_test_situations"] = 100
    assert any("test situations" in n for n in compare_leaderboards(base, other).notes)


def test_the_harness_cli_exposes_compare_with_the_same_exit_codes(tmp_path, base):
    import subprocess
    import sys

    worse = edit(base, "ioc", "vanilla", ("loss_over_min_pct", "mean"), 30.0)
    for name, board in (("base", base), ("worse", worse)):
        (tmp_path / f"{name}.json").write_text(json.dumps(board))
    (tmp_path / "garbage.json").write_text("{")

    def harness(*args):
        return subprocess.run([sys.executable, "-m", "harness", "compare", *map(str, args)],
                              capture_output=True, text=True, timeout=120).returncode

    assert harness(tmp_path / "base.json", tmp_path / "base.json") == 0
    assert harness(tmp_path / "base.json", tmp_path / "worse.json") == 1
    assert harness(tmp_path / "base.json", tmp_path / "garbage.json") == 2


# ------------------------------------------------------------------------------------------------
# --paired (issue 15 item 5)
def _replicated_board(n_replications, shift_b=0.0, n=30):
    """A suite's leaderboard from ``n_replications`` replications; replication r's situations have
    their own keys and losses (replication 1 is much harder), so pooled means move with the count."""
    import numpy as np

    from harness.report.leaderboard import build_leaderboard
    from tests.stats.synthetic import replicated

    noise = np.random.default_rng(1).normal(0.0, 1.0, n)
    reps = []
    for r in range(n_replications):
        level = 5.0 + 20.0 * r  # different situations, different difficulty: nothing about the methods
        reps.append({("a", None): level + np.linspace(0, 10, n), ("b", None): level + np.linspace(0, 10, n)
                     + 4.0 + noise + (shift_b if r == 0 else 0.0)})
    return build_leaderboard("suite", [replicated(reps, n)], {"situations": {"test": n}, "replications": n_replications},
                             n_boot=200, seed=0, created="2026-01-01T00:00:00Z", git="test")


def test_paired_compare_exits_0_across_replication_seeds_when_nothing_changed(tmp_path):
    base, new = _replicated_board(1), _replicated_board(2)
    unpaired = run(tmp_path, base, new)
    assert unpaired.exit_code == 1  # the pooled means moved by 10 pp: the unpaired check cannot tell why
    result = run(tmp_path, base, new, "--paired", "--format", "json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert not report["worse"]
    loss = [c for c in report["within_tolerance"] if c["metric"] == "loss_mean"]
    assert loss and all(c["n_paired"] == 30 and c["delta"] == 0.0 and c["p"] == 1.0 for c in loss)
    assert any("rates not compared" in note for note in report["notes"])


def test_paired_compare_exits_1_on_a_planted_regression(tmp_path):
    base, new = _replicated_board(1), _replicated_board(2, shift_b=3.0)
    result = run(tmp_path, base, new, "--paired", "--format", "json")
    assert result.exit_code == 1, result.output
    worse = json.loads(result.output)["worse"]
    assert [(c["method"], c["metric"]) for c in worse] == [("b", "loss_mean"), ("b", "loss_median")]
    assert worse[0]["delta"] == pytest.approx(3.0) and worse[0]["p"] < 0.05


def test_paired_compare_needs_significance_as_well_as_tolerance(tmp_path):
    import numpy as np

    from harness.report.leaderboard import build_leaderboard
    from tests.stats.synthetic import experiment, keys

    k = keys(6)
    a = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    make = lambda losses: build_leaderboard("s", [experiment({("m", None): losses}, k)],  # noqa: E731
                                            {"situations": {"test": 6}}, 0, 0, "2026-01-01T00:00:00Z", "t")
    # one situation 30 pp worse: the mean moves 5 pp (beyond tolerance) but 1 of 6 is not significant
    spike = make(a + np.array([30.0, 0, 0, 0, 0, 0]))
    assert run(tmp_path, make(a), spike).exit_code == 1
    assert run(tmp_path, make(a), spike, "--paired").exit_code == 0
    # a leaderboard without per-situation losses (the old format) is compared unpaired, noted
    old = copy.deepcopy(make(a))
    del old["experiments"][0]["rows"][0]["per_situation"]
    result = run(tmp_path, old, spike, "--paired")
    assert result.exit_code == 1 and "compared unpaired" in result.output
