"""Shards for CI matrices and merged caches (issue 19 item 5), through the real CLI."""

from __future__ import annotations

import json
import shutil
import sqlite3

import pytest

from harness.errors import BadInputError
from harness.shards import MergeError, Shard, in_shard, merge_caches, parse_shard
from harness.store import STORE_SCHEMA, Store

from tests.helpers import run_harness

# smoke.yaml, smaller: a few situations, learners and baselines (one that re-runs the optimizer)
SUITE = """\
name: shard-fixture
robot: panda
task:
  goal_set: {yaw_samples: 8}
optimizer:
  plugin: goalset_chomp
  params: {n_waypoints: 32, max_iterations: 40}
splits:
  train: {count: 3, seed: 101}
  validation: {count: 2, seed: 202}
  test: {count: 2, seed: 303, target: {x: [0.5, 0.7], y: [-0.25, 0.25]}}
experiments:
  - {name: main, train: train, validation: validation, test: test}
methods:
  - {learner: ioc}
  - {learner: random}
  - {learner: oracle}
  - {learner: nearest_neighbour}
report: {figures: false}
"""


def test_shard_arguments_are_checked():
    assert parse_shard("2/3") == Shard(2, 3)
    for bad in ("0/3", "4/3", "1", "a/b", "1/0"):
        with pytest.raises(BadInputError):
            parse_shard(bad)


def test_every_run_key_is_in_exactly_one_shard():
    import hashlib

    keys = [hashlib.sha256(str(i).encode()).hexdigest() for i in range(3000)]
    for n in (1, 2, 3, 7):
        owners = [[k for k in range(1, n + 1) if in_shard(key, Shard(k, n))] for key in keys]
        assert all(len(o) == 1 for o in owners)
        sizes = [sum(o == [k] for o in owners) for k in range(1, n + 1)]
        assert all(abs(size - len(keys) / n) < 0.15 * len(keys) / n for size in sizes)  # about even


def _comparable(board: dict) -> dict:
    """The leaderboard without what may differ between two runs of the same suite: timings,
    cache counts, the creation time and the commit."""
    board = json.loads(json.dumps(board))
    for key in ("created", "git"):
        board.pop(key, None)
    for k in ("wall_s", "experience_wall_s", "stages_s", "optimizer_runs", "cached_runs"):
        board["dataset"].pop(k, None)
    for exp in board["experiments"]:
        for row in exp["rows"]:
            for k in [k for k in row if k.endswith(("_s", "_ms"))]:
                row.pop(k)
    return board


def _run(*args):
    out = run_harness("run", *map(str, args), "--executor", "serial", timeout=900)
    assert out.returncode in (0, 3), out.stderr[-3000:]
    return out


@pytest.mark.slow
def test_shards_merged_give_the_unsharded_leaderboard_computing_nothing(tmp_path):
    suite = tmp_path / "suite.yaml"
    suite.write_text(SUITE)
    shard_caches = []
    for k in (1, 2):
        cache = tmp_path / f"cache{k}"
        out = _run(suite, "--shard", f"{k}/2", "--cache", cache, "--out", tmp_path / f"out{k}")
        summary = json.loads((tmp_path / f"out{k}" / "shard.json").read_text())
        assert summary["shard"] == f"{k}/2" and summary["cached_runs"] == 0
        assert not (tmp_path / f"out{k}" / "leaderboard.json").exists()
        shard_caches.append((cache, summary))
    assert all(s["optimizer_runs"] > 0 for _, s in shard_caches)

    merged = tmp_path / "merged"
    out = run_harness("merge", *[c for c, _ in shard_caches], "--into", merged)
    assert out.returncode == 0, out.stderr
    with Store.open(merged) as store:
        assert len(store) == sum(s["optimizer_runs"] for _, s in shard_caches)
    # merging again adds nothing and is not a conflict
    assert run_harness("merge", shard_caches[0][0], "--into", merged).returncode == 0

    _run(suite, "--cache", merged, "--out", tmp_path / "from_merged")
    from_merged = json.loads((tmp_path / "from_merged" / "leaderboard.json").read_text())
    assert from_merged["dataset"]["optimizer_runs"] == 0  # every experience run came from the shards

    _run(suite, "--cache", tmp_path / "whole", "--out", tmp_path / "whole_out")
    whole = json.loads((tmp_path / "whole_out" / "leaderboard.json").read_text())
    assert whole["dataset"]["optimizer_runs"] == sum(s["optimizer_runs"] for _, s in shard_caches)
    assert _comparable(from_merged) == _comparable(whole)


def _store_with(directory, rows):
    """A real cache holding the given (row, trajectory) pairs."""
    with Store.open(directory) as store:
        for row, traj in rows:
            store.commit(row, traj)


def _row(key: str, cost: float) -> dict:
    from harness.store import RUN_COLUMNS

    row = {c: "" for c in RUN_COLUMNS}
    row.update(run_key=key, situation_id="s", situation_key="k", split="train", yaw_index=0, yaw=0.0,
               final_yaw=0.0, goal_q="[0]", cost=cost, cost_prior=cost, cost_obstacle=0.0, status="converged",
               iterations=3, wall_s=0.01, collision_free=True, error="", optimizer="o", optimizer_version="1",
               init="straight_line")
    return row


def test_merge_refuses_conflicts_and_damage_and_writes_nothing(tmp_path):
    import numpy as np

    traj = np.linspace(0, 1, 14).reshape(7, 2)
    a, b, into = tmp_path / "a", tmp_path / "b", tmp_path / "into"
    _store_with(a, [(_row("a" * 64, 1.0), traj), (_row("c" * 64, 3.0), traj)])
    _store_with(b, [(_row("b" * 64, 2.0), traj), (_row("c" * 64, 3.5), traj)])  # same run, other result
    with pytest.raises(MergeError, match="cccc.*disagree on cost"):
        merge_caches([a, b], into)
    assert len(Store.open(into)) == 0

    # identical duplicates (wall time aside) are fine
    shutil.rmtree(b)
    same = _row("c" * 64, 3.0)
    same["wall_s"] = 9.0
    _store_with(b, [(_row("b" * 64, 2.0), traj), (same, traj)])
    report = merge_caches([a, b], into)
    assert (report.runs_added, report.runs_present) == (3, 0)
    with Store.open(into) as store:
        assert np.array_equal(store.load_trajectory("b" * 64), traj)

    # a damaged artifact in a source refuses the merge and is left where it is
    artifact = a / "artifacts" / "aa" / f"{'a' * 64}.npz"
    artifact.write_bytes(artifact.read_bytes()[:-3] + b"xyz")
    with pytest.raises(MergeError, match="checksum-mismatch"):
        merge_caches([a], tmp_path / "other")
    assert artifact.exists()

    # a conflict with what the target already holds
    c = tmp_path / "c"
    _store_with(c, [(_row("b" * 64, 2.5), traj)])
    with pytest.raises(MergeError, match="target"):
        merge_caches([c], into)


def test_merge_refuses_a_directory_that_is_not_a_cache(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(MergeError, match="not an experience cache"):
        merge_caches([tmp_path / "empty"], tmp_path / "into")
    assert not (tmp_path / "empty" / f"runs-v{STORE_SCHEMA}.sqlite").exists()


def test_merge_refuses_goal_sets_that_differ(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d, n in ((a, 1), (b, 2)):
        _store_with(d, [])
        (d / "goalsets").mkdir()
        (d / "goalsets" / "x.json").write_text(json.dumps({"n_yaw": n}))
    with pytest.raises(MergeError, match="goal set x.json"):
        merge_caches([a, b], tmp_path / "into")
    assert not sqlite3.connect(tmp_path / "into" / f"runs-v{STORE_SCHEMA}.sqlite").execute(
        "SELECT COUNT(*) FROM runs").fetchone()[0]
