"""Paired statistics on synthetic choice tables whose answer is known (issue 15 item 1)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import wilcoxon

from harness import stats
from harness.report.leaderboard import build_leaderboard, leaderboard_frame, leaderboard_markdown

from tests.stats.synthetic import base_losses, experiment, keys, replicated, shifted_losses

N = 30


def _board(exp, n_boot=500):
    return build_leaderboard("synthetic", [exp], {"situations": {"test": N}}, n_boot=n_boot, seed=0,
                             created="2026-01-01T00:00:00Z", git="test")


def _rows(board):
    return {(r["method"], r["variant"]): r for r in board["experiments"][0]["rows"]}


def test_two_identical_methods_are_one_rank_group_and_zero_differences_do_not_crash():
    same = base_losses(N)
    board = _board(experiment({("a", None): same, ("b", None): same.copy(),
                               ("worse", None): shifted_losses(N, 10.0)}, keys(N)))
    rows = _rows(board)
    assert rows[("a", None)]["rank_group"] == rows[("b", None)]["rank_group"] == 1
    assert rows[("worse", None)]["rank_group"] == 2
    pv = rows[("b", None)]["paired_vs_best"]
    assert pv["reference"] == "a" and pv["difference_mean"] == 0.0 and pv["p"] == 1.0 and pv["n"] == N
    assert stats.wilcoxon_p(np.zeros(12)) == 1.0 and stats.wilcoxon_p([]) is None


def test_a_method_shifted_by_a_clear_margin_is_significant():
    board = _board(experiment({("best", None): base_losses(N), ("shifted", None): shifted_losses(N, 3.0)}, keys(N)))
    pv = _rows(board)[("shifted", None)]["paired_vs_best"]
    assert pv["p"] < 1e-4 and pv["p_holm"] < 0.05
    assert pv["difference_mean"] == pytest.approx(3.0, abs=0.5)
    assert pv["difference_ci95"][0] > 0.0  # the interval excludes no difference
    assert _rows(board)[("shifted", None)]["rank_group"] == 2


def test_holm_correction_is_applied_to_the_rank_groups():
    noise = np.random.default_rng(0).normal(0.0, 1.0, N)
    best = base_losses(N)
    a, b = best + noise + 0.46, best + noise + 0.44
    raw = [wilcoxon(a - best).pvalue, wilcoxon(b - best).pvalue]
    assert max(raw) < 0.05  # each alone is significant ...
    assert min(stats.holm(raw)) >= 0.05  # ... but not after Holm over the two comparisons
    rows = _rows(_board(experiment({("best", None): best, ("a", None): a, ("b", None): b}, keys(N))))
    assert {r["rank_group"] for r in rows.values()} == {1}
    assert all(r["paired_vs_best"]["p"] < 0.05 <= r["paired_vs_best"]["p_holm"]
               for k, r in rows.items() if k != ("best", None))


def test_holm_step_down_on_hand_made_numbers():
    assert stats.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert stats.holm([0.5, 0.001]) == pytest.approx([0.5, 0.002])
    assert stats.holm([0.9, 0.8]) == pytest.approx([1.0, 1.0])  # capped at 1, monotone
    assert stats.holm([0.02, 0.3, 0.04]) == pytest.approx([0.06, 0.3, 0.08])


def test_rank_groups_repeat_on_the_remaining_methods():
    best = base_losses(N)
    methods = {"best": best, "tie": best + 0.0, "mid": shifted_losses(N, 5.0, seed=1),
               "mid_tie": shifted_losses(N, 5.0, seed=2), "far": shifted_losses(N, 20.0, seed=3)}
    k = keys(N)
    groups = stats.rank_groups({m: dict(zip(k, v)) for m, v in methods.items()})
    assert groups == {"best": 1, "tie": 1, "mid": 2, "mid_tie": 2, "far": 3}
    assert stats.rank_groups({"broken": {}, "ok": dict(zip(k, best))}) == {"broken": None, "ok": 1}


def test_the_paired_bootstrap_is_seeded_and_reproducible():
    k = keys(N)
    a, b = dict(zip(k, shifted_losses(N, 1.0))), dict(zip(k, base_losses(N)))
    first, again, other = stats.paired(a, b, 800, seed=3), stats.paired(a, b, 800, seed=3), stats.paired(a, b, 800, 4)
    assert first == again and first.ci95 != other.ci95
    assert first.ci95[0] < first.mean < first.ci95[1]
    board1 = _board(experiment({("x", None): base_losses(N), ("y", None): shifted_losses(N, 1.0)}, k))
    board2 = _board(experiment({("x", None): base_losses(N), ("y", None): shifted_losses(N, 1.0)}, k))
    assert json.dumps(board1) == json.dumps(board2)


def test_pairs_only_the_shared_situations():
    k = keys(N)
    a = dict(zip(k, base_losses(N) + 1.0))
    b = dict(zip(k[5:], base_losses(N)[5:]))
    result = stats.paired(a, b, 0, 0)
    assert result.n == N - 5 and result.mean == pytest.approx(1.0) and result.ci95 is None


def test_vanilla_vs_data_efficient_line_in_json_and_markdown():
    exp = experiment({("svm", "data_efficient"): base_losses(N), ("svm", "vanilla"): shifted_losses(N, 4.0),
                      ("ioc", "data_efficient"): base_losses(N) + 8.0, ("ioc", "vanilla"): base_losses(N) + 8.0},
                     keys(N))
    board = _board(exp)
    comparisons = {c["method"]: c for c in board["experiments"][0]["variant_comparisons"]}
    assert comparisons["svm"]["difference_mean"] == pytest.approx(-4.0, abs=0.5)
    assert comparisons["svm"]["p"] < 1e-4 and comparisons["svm"]["data_efficient_better"] is True
    assert comparisons["ioc"]["p"] == 1.0 and comparisons["ioc"]["data_efficient_better"] is False
    md = leaderboard_markdown(board)
    assert "| group | method |" in md
    assert "svm: data-efficient − vanilla -3." in md or "svm: data-efficient − vanilla -4." in md
    assert "data-efficient better" in md
    assert "ioc: data-efficient − vanilla +0.00 pp" in md and "no significant difference" in md
    frame = leaderboard_frame(board)
    assert list(frame.columns[-9:]) == ["rank_group", "diff_vs_best_mean", "diff_vs_best_ci95_low",
                                        "diff_vs_best_ci95_high", "diff_vs_best_p", "diff_vs_best_p_holm",
                                        "replications_n", "replications_mean", "replications_std"]
    assert frame.set_index(["method", "variant"]).loc[("svm", "data_efficient"), "rank_group"] == 1


def test_noise_floor_is_shown_beside_the_table_when_present():
    exp = experiment({("a", None): base_losses(N)}, keys(N))
    board = build_leaderboard("s", [exp], {"situations": {"test": N},
                                           "noise_floor_pct": {"median": 0.31, "p90": 1.2, "n": 64}},
                              n_boot=0, seed=0, created="2026-01-01T00:00:00Z", git="test")
    assert "noise floor" in leaderboard_markdown(board) and "median 0.31, 90th percentile 1.2," in leaderboard_markdown(board)
    assert "noise floor" not in leaderboard_markdown(_board(exp))


def test_replications_pool_situations_and_report_mean_and_std():
    reps = [{("a", None): base_losses(N) + r, ("b", None): base_losses(N) + r + 5.0} for r in range(3)]
    board = _board(replicated(reps, N))
    rows = _rows(board)
    a = rows[("a", None)]
    assert a["n_test_situations"] == 3 * N and len(a["per_situation"]) == 3 * N
    assert a["replications"]["n"] == 3
    assert a["replications"]["mean"] == pytest.approx(base_losses(N).mean() + 1.0)
    assert a["replications"]["std"] == pytest.approx(1.0)
    assert [e["loss_mean"] for e in a["replications"]["per_replication"]] == pytest.approx(
        [base_losses(N).mean() + r for r in range(3)])
    assert rows[("b", None)]["paired_vs_best"]["n"] == 3 * N  # every replication's situation is a pair
    assert "mean ± std over replications" in leaderboard_markdown(board)
