"""Splits read from a situations file (``situations_file:``, issue 18 item 2): every problem a run would
hit is a ``FILE:LINE:COL`` problem of validation, and the worlds are the file's, as given."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

from harness.errors import SuiteError
from harness.fixed_splits import NOT_IN_FILE, FixedSplitProblem
from harness.interop.situations_file import FixedSituation, payload_of
from harness.suite import load_suite
from harness.world.situations import Situation

SUITE = textwrap.dedent("""\
    name: fixed
    robot: panda
    task:
      goal_set: {yaw_samples: 4, min_goals: 2}
    splits:
      train: {count: 2, seed: 1}
      test:
        situations_file: situations.json
    experiments:
      - {name: main, train: train, test: test}
    methods:
      - {learner: random}
    """)


def situation(k: int) -> Situation:
    return Situation.from_dict({
        "split": "elsewhere", "index": 7 + k, "robot": "panda", "start": [0.1 * k, -0.5, 0, -2.0, 0, 1.6, 0.8],
        "table": {"size": [0.8, 1.2, 0.2], "position": [0.75, 0.0, 0.1]},
        "target": {"radius": 0.03, "height": 0.2, "position": [0.45 + 0.01 * k, 0.0, 0.3]},
        "obstacles": [{"type": "box", "size": [0.05, 0.05, 0.2], "position": [0.45, 0.2, 0.3]}]})


def write_file(folder, goals_per_situation=(3, 2), robot="panda", yaw_samples=4, split="test"):
    fixed = [FixedSituation(situation(k), [(i, i * np.pi / 2, np.full(7, 0.1 * i + k)) for i in range(n)])
             for k, n in enumerate(goals_per_situation)]
    path = folder / "situations.json"
    path.write_text(json.dumps(payload_of({split: fixed}, robot, yaw_samples, 0.0)))
    return path


def problems(folder, text: str) -> list[str]:
    path = folder / "suite.yaml"
    path.write_text(text)
    with pytest.raises(SuiteError) as info:
        load_suite(path)
    return [p.removeprefix(f"{path}:") for p in info.value.problems]


def at(text: str, token: str) -> str:
    """``LINE:COL`` of the first ``token`` of ``text``."""
    for n, line in enumerate(text.splitlines(), 1):
        if token in line:
            return f"{n}:{line.index(token) + 1}"
    raise AssertionError(token)


def test_a_fixed_split_validates_with_the_files_count_and_an_absolute_path(tmp_path):
    write_file(tmp_path)
    (tmp_path / "suite.yaml").write_text(SUITE)
    suite = load_suite(tmp_path / "suite.yaml")
    spec = suite.splits["test"]
    assert spec.fixed and spec.count == 2 and spec.situations_file == str(tmp_path / "situations.json")
    assert not suite.splits["train"].fixed


@pytest.mark.parametrize("case, edit, token, message", [
    ("missing file", lambda t: t.replace("situations.json", "nowhere.json"), "situations_file", "does not exist"),
    ("unknown split", lambda t: t.replace("situations.json", "situations.json\n    situations_split: val"),
     "situations_split", "has no split 'val'; it has test"),
    ("too many", lambda t: t.replace("situations_file", "count: 3\n    situations_file"), "count: 3",
     "count 3, but its split 'test' has 2 situations"),
    ("seed given", lambda t: t.replace("situations_file", "seed: 4\n    situations_file"), "test:",
     "not sampled: seed do not apply"),
    ("derived from", lambda t: t.replace("situations_file", "derive_from: train\n    situations_file"), "test:",
     "derive_from"),
    ("unsampled", lambda t: t.replace("{count: 2, seed: 1}", "{count: 2}"), "train:", "a sampled split needs seed"),
    ("too few goals", lambda t: t.replace("min_goals: 2", "min_goals: 3"), "situations_file",
     "situation test/1: 2 goals, fewer than task.goal_set.min_goals (3)"),
    ("other discretisation", lambda t: t.replace("yaw_samples: 4", "yaw_samples: 8"), "situations_file",
     "goal sets of 4 yaw samples; the suite's task.goal_set.yaw_samples is 8"),
])
def test_problems_of_a_fixed_split_have_their_place(tmp_path, case, edit, token, message):
    write_file(tmp_path)
    text = edit(SUITE)
    got = problems(tmp_path, text)
    assert len(got) == 1, got
    assert got[0].startswith(at(text, token) + ":"), (case, got)
    assert message in got[0], (case, got)


def test_an_unreadable_file_and_another_robots_file_are_problems(tmp_path):
    write_file(tmp_path, robot="ur5")
    [got] = problems(tmp_path, SUITE)
    assert got.startswith(at(SUITE, "situations_file")) and "situations of the 'ur5', the suite's robot is 'panda'" in got
    (tmp_path / "situations.json").write_text("{not json")
    [got] = problems(tmp_path, SUITE)
    assert got.startswith(at(SUITE, "situations_file")) and "cannot read a situations file" in got


def test_worlds_are_the_files_situations_and_goals_and_never_redrawn(tmp_path):
    from harness.pipeline import replication_suite
    from harness.world.robot import load_robot
    from harness.worlds import build_world, build_worlds

    write_file(tmp_path)
    (tmp_path / "suite.yaml").write_text(SUITE)
    suite = load_suite(tmp_path / "suite.yaml")
    robot = load_robot("panda")
    worlds = build_worlds(suite, robot, None, splits=["test"])["test"]
    assert [w.situation.situation_id for w in worlds] == ["test/0", "test/1"]
    for k, w in enumerate(worlds):
        assert w.situation.key() == situation(k).key()  # same geometry: the same run keys as when sampled
        assert w.redraws == 0 and w.goal_set.n_yaw == 4
        n = 3 - k
        assert [g.yaw_index for g in w.goal_set.goals] == list(range(n))
        np.testing.assert_array_equal(w.goal_set.goals[-1].q, np.full(7, 0.1 * (n - 1) + k))
        assert list(w.goal_set.free) == [i < n for i in range(4)]
        assert w.goal_set.dropped == {i: NOT_IN_FILE for i in range(n, 4)}
    assert build_world(suite, robot, "test", 1, None).situation == worlds[1].situation
    # a replication redraws the sampled split only
    again = replication_suite(suite, 2)
    assert again.splits["test"] == suite.splits["test"] and again.splits["train"].seed != suite.splits["train"].seed

    # the file changed after validation: building the worlds names the file and the situation
    write_file(tmp_path, goals_per_situation=(3, 1))
    with pytest.raises(FixedSplitProblem, match=r"situations\.json'.*situation test/1: 1 goals, fewer than"):
        build_worlds(suite, robot, None, splits=["test"])
