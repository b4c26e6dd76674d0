"""`harness history` on three leaderboards of the smoke suite, one with a planted regression
(issue 18 item 3): the table and the plot mark that method at that run, and only there."""

from __future__ import annotations

import copy
import json
import subprocess

import pytest

from tests.helpers import run_harness

pytestmark = pytest.mark.slow  # uses the shared smoke run

PLANTED = ("ioc", "vanilla")


def _plant(board: dict, points: float) -> dict:
    """Every per-situation loss of PLANTED worse by ``points``, summary values to match."""
    for row in board["experiments"][0]["rows"]:
        if (row["method"], row["variant"]) == PLANTED:
            row["per_situation"] = {k: v + points for k, v in row["per_situation"].items()}
            losses = sorted(row["per_situation"].values())
            n = len(losses)
            row["loss_over_min_pct"]["mean"] = sum(losses) / n
            row["loss_over_min_pct"]["median"] = (losses[(n - 1) // 2] + losses[n // 2]) / 2
            return board
    raise AssertionError("the smoke leaderboard has no ioc (vanilla) row")


@pytest.fixture(scope="module")
def leaderboards(smoke_run, tmp_path_factory):
    """The smoke run itself (a directory) and two later leaderboards, the last one regressed."""
    out, _ = smoke_run
    board = json.loads((out / "leaderboard.json").read_text())
    assert len(board["experiments"][0]["rows"][0]["per_situation"]) == 4
    root = tmp_path_factory.mktemp("history")
    paths = [out]
    for i, hour in ((1, 23), (2, 23)):
        b = copy.deepcopy(board)
        b["created"] = f"2099-01-0{i}T{hour}:00:00Z"  # after the smoke run's own time
        if i == 2:
            _plant(b, 5.0)
        path = root / f"run{i}.json"
        path.write_text(json.dumps(b))
        paths.append(path)
    return paths, root


def _marked(md: str) -> list[str]:
    """Table rows with a cell marked as worse."""
    return [ln for ln in md.splitlines() if ln.startswith("| ") and "▲" in ln]


def _history(tmp_path, *args):
    result = run_harness("history", *args, "--out", tmp_path)
    return result, (tmp_path / "history.md").read_text() if (tmp_path / "history.md").exists() else ""


def test_the_planted_regression_is_marked_at_its_run_only(leaderboards, tmp_path):
    paths, _ = leaderboards
    # given newest first: the runs are put in their recorded order
    # n = 4 situations: the smallest two-sided Wilcoxon p is 0.125, so alpha must exceed it
    result, md = _history(tmp_path, *reversed(paths), "--alpha", "0.2", "--fail-on-regression")
    assert result.returncode == 1, result.stderr  # the newest run regressed
    lines = md.splitlines()
    runs = [ln for ln in lines if ln.startswith("| 1 |") or ln.startswith("| 2 |") or ln.startswith("| 3 |")]
    assert [r.split("|")[5].strip() for r in runs[:3]] == [f"`{paths[0] / 'leaderboard.json'}`",
                                                           f"`{paths[1]}`", f"`{paths[2]}`"]
    marked = _marked(md)
    assert marked and all(ln.startswith("| ioc (vanilla) |") for ln in marked)
    for ln in marked:  # only in the third column
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert "▲" not in cells[1] and "▲" not in cells[2] and cells[3].endswith("▲**")
    regressions = md.split("## Regressions")[1].split("##")[0]
    assert "run 3: `main: ioc (vanilla)` loss over min, mean (%)" in regressions
    assert "paired over 4 situations, Wilcoxon p 0.125" in regressions
    png = (tmp_path / "history.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_without_significance_nothing_is_marked(leaderboards, tmp_path):
    paths, _ = leaderboards
    result, md = _history(tmp_path, *paths, "--fail-on-regression")  # alpha 0.05 > any p with n = 4
    assert result.returncode == 0, result.stderr
    assert not _marked(md) and "None: no method got worse" in md


def test_two_identical_runs_have_no_regression(leaderboards, tmp_path):
    paths, _ = leaderboards
    result, md = _history(tmp_path, paths[0], paths[1], "--alpha", "0.2", "--fail-on-regression")
    assert result.returncode == 0, result.stderr
    assert not _marked(md)


def test_order_by_git_commit(leaderboards, tmp_path):
    paths, root = leaderboards
    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    commits = []
    for i in range(2):
        subprocess.run([*git, "commit", "-q", "--allow-empty", "-m", str(i)], check=True)
        commits.append(subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True,
                                      check=True).stdout.strip())
    # the regressed leaderboard is the *older* commit but the newer time
    older, newer = (json.loads(p.read_text()) for p in paths[2:0:-1])
    older["git"], newer["git"] = commits[0][:7] + "-dirty", commits[1][:7]
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(older))
    b.write_text(json.dumps(newer))
    out = tmp_path / "o"
    result = run_harness("history", b, a, "--order", "commit", "--repo", repo, "--alpha", "0.2", "--out", out)
    assert result.returncode == 0, result.stderr
    md = (out / "history.md").read_text()
    assert md.index("`" + str(a) + "`") < md.index("`" + str(b) + "`")  # commit order, not time order
    # going from the regressed run to the good one is an improvement: nothing marked
    assert not _marked(md)


def test_unreadable_input_is_exit_2(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text("{}")
    result = run_harness("history", bad, "--out", tmp_path)
    assert result.returncode == 2 and "not a leaderboard" in result.stderr
