"""Replications (issue 15 item 2): derived split seeds, replication 0 unchanged, the suite field."""

from __future__ import annotations

import pytest

from harness.errors import HarnessError
from harness.pipeline import replication_seed, replication_suite
from harness.suite import load_suite

SUITE = """\
name: reps
splits:
  train: {count: 3, seed: 101}
  test: {count: 2, seed: 303}
experiments:
  - {name: main, train: train, test: test}
methods:
  - {learner: random}
"""


def _suite(tmp_path, extra=""):
    path = tmp_path / "suite.yaml"
    path.write_text(SUITE + extra)
    return load_suite(path)


def test_replication_0_keeps_the_suite_seeds_and_later_ones_are_derived_deterministically():
    assert replication_seed(101, 0) == 101
    seeds = [replication_seed(101, r) for r in range(1, 6)]
    assert len(set(seeds)) == 5 and 101 not in seeds and all(0 <= s < 2 ** 32 for s in seeds)
    assert seeds == [replication_seed(101, r) for r in range(1, 6)]  # the same on every call and machine
    assert replication_seed(101, 1) != replication_seed(303, 1)  # independent per split seed
    assert replication_seed(7, 1) == 369571992  # pinned: a change here invalidates caches of replications >= 1


def test_replication_suite_changes_only_the_split_seeds(tmp_path):
    suite = _suite(tmp_path, "replications: 3\n")
    assert suite.replications == 3
    assert replication_suite(suite, 0) is suite
    r2 = replication_suite(suite, 2)
    assert {k: s.seed for k, s in r2.splits.items()} == {"train": replication_seed(101, 2), "test": replication_seed(303, 2)}
    assert r2.model_dump(exclude={"splits"}) == suite.model_dump(exclude={"splits"})
    assert {k: s.model_dump(exclude={"seed"}) for k, s in r2.splits.items()} == \
        {k: s.model_dump(exclude={"seed"}) for k, s in suite.splits.items()}


def test_replications_default_to_1_and_must_be_positive(tmp_path):
    assert _suite(tmp_path).replications == 1
    with pytest.raises(HarnessError, match="replications"):
        _suite(tmp_path, "replications: 0\n")
