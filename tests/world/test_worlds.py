"""build_worlds in the driver and through an executor: the same worlds, the driver's cache, clear failures."""

import json

import numpy as np
import pytest

from harness.errors import SceneError
from harness.executors import Executor, RunFailure, SerialExecutor, make_executor
from harness.suite import load_suite
from harness.worlds import MAX_REDRAWS, build_world, build_worlds
from harness.world.robot import load_robot
from tests.helpers import write_suite

# min_goals 6 of 8 with clutter close to the bottle: several situations need redraws (one needs 12)
SUITE = """
name: builder
task: {goal_set: {yaw_samples: 8, ik_restarts: 3, min_goals: 6}}
splits:
  train: {count: 4, seed: 1, clutter: {count: [2, 3], distance: [0.2, 0.3]}}
  test: {count: 3, seed: 2, clutter: {count: [1, 2], distance: [0.2, 0.3]}}
experiments: [{name: main, train: train, test: test}]
methods: [{learner: random}]
"""

# the bottle beyond the Panda's reach: every draw drops every goal
UNREACHABLE = """
name: unreachable
task: {goal_set: {yaw_samples: 4, ik_restarts: 1, min_goals: 1}}
splits:
  train: {count: 2, seed: 1, target: {x: [1.08, 1.1], y: [0.0, 0.1]}, clutter: {count: [0, 0]}}
  test: {count: 1, seed: 2, clutter: {count: [0, 0]}}
experiments: [{name: main, train: train, test: test}]
methods: [{learner: random}]
"""


class Recording(Executor):
    """The serial executor, remembering every item it was given."""

    def __init__(self):
        self.inner = SerialExecutor()
        self.items = []

    def run(self, fn, items, window=None, timeout_s=None, retries=0, warm_up=None):
        for item, result in self.inner.run(fn, items, window, timeout_s, retries, warm_up):
            self.items.append(item)
            yield item, result


class FailingOne(Recording):
    """Runs every item serially except situation ``index`` of the train split, which 'crashes'."""

    def __init__(self, index):
        super().__init__()
        self.index = index

    def run(self, fn, items, window=None, timeout_s=None, retries=0, warm_up=None):
        for item in items:
            if item.split == "train" and item.index == self.index:
                yield item, RunFailure("crashed", "the worker process was killed by SIGKILL while running this item")
            else:
                yield from super().run(fn, [item], window, timeout_s, retries, warm_up)


def _suite(tmp_path, text, name="suite.yaml"):
    return load_suite(write_suite(tmp_path, text, name))


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    return _suite(tmp_path_factory.mktemp("builder"), SUITE)


@pytest.fixture(scope="module")
def serial_worlds(suite, robot):
    return build_worlds(suite, robot, None)


def _assert_same(a, b):
    assert list(a) == list(b)
    for split in a:
        assert len(a[split]) == len(b[split])
        for wa, wb in zip(a[split], b[split]):
            assert wa.situation == wb.situation and wa.redraws == wb.redraws
            ga, gb = wa.goal_set, wb.goal_set
            assert ga.n_yaw == gb.n_yaw and ga.dropped == gb.dropped
            assert ga.free.dtype == gb.free.dtype and np.array_equal(ga.free, gb.free)
            assert ga.region.frame == gb.region.frame
            assert ga.region.center.tobytes() == gb.region.center.tobytes()
            assert [(g.yaw_index, g.yaw) for g in ga.goals] == [(g.yaw_index, g.yaw) for g in gb.goals]
            for qa, qb in zip(ga.configurations(), gb.configurations()):
                assert qa.tobytes() == qb.tobytes()  # bit for bit


def test_the_suite_redraws(serial_worlds, suite):
    redraws = [w.redraws for ws in serial_worlds.values() for w in ws]
    assert max(redraws) > 1 and min(redraws) == 0  # several rounds, and some situations settle at once
    assert all(len(w.goal_set.goals) >= suite.task.goal_set.min_goals for ws in serial_worlds.values() for w in ws)


def test_process_executor_builds_the_serial_worlds(serial_worlds, suite, robot, tmp_path):
    with make_executor("process", workers=2) as ex:
        worlds = build_worlds(suite, robot, tmp_path, executor=ex)
    _assert_same(serial_worlds, worlds)
    # read back from the cache the driver wrote, without an executor: the same worlds again
    _assert_same(serial_worlds, build_worlds(suite, robot, tmp_path))


def test_one_worker_and_serial_executor_agree(serial_worlds, suite, robot):
    with make_executor("process", workers=1) as ex:
        _assert_same(serial_worlds, build_worlds(suite, robot, None, executor=ex))
    _assert_same(serial_worlds, build_worlds(suite, robot, None, executor=SerialExecutor()))


def test_cache_is_written_once_and_reused(serial_worlds, suite, robot, tmp_path):
    ex = Recording()
    worlds = build_worlds(suite, robot, tmp_path, executor=ex)
    draws = sum(w.redraws + 1 for ws in serial_worlds.values() for w in ws)
    assert len(ex.items) == draws  # one task per draw, redraws included
    files = sorted((tmp_path / "goalsets").glob("*"))
    assert len(files) == draws and all(f.suffix == ".json" for f in files)  # no temporary files left
    assert all(json.loads(f.read_text())["n_yaw"] == 8 for f in files)
    _assert_same(serial_worlds, worlds)

    again = Recording()
    _assert_same(serial_worlds, build_worlds(suite, robot, tmp_path, executor=again))
    assert again.items == []  # everything came from the cache


def test_a_failed_task_names_split_and_situation(suite, robot, tmp_path):
    with pytest.raises(SceneError, match=r"(?s)split 'train', situation 2: building its goal set .*crashed.*SIGKILL"):
        build_worlds(suite, robot, tmp_path, executor=FailingOne(2))
    # the round's other goal sets were cached: a rerun solves only the failed first draw (and redraws)
    ex = Recording()
    build_worlds(suite, robot, tmp_path, executor=ex)
    assert [(i.split, i.index) for i in ex.items if i.attempt == 0] == [("train", 2)]


def test_exhausted_redraws_report_as_in_the_serial_path(robot, tmp_path):
    suite = _suite(tmp_path, UNREACHABLE)
    with pytest.raises(SceneError) as serial:
        build_worlds(suite, robot, None, splits=["train"])
    ex = Recording()
    with pytest.raises(SceneError) as parallel:
        build_worlds(suite, robot, None, splits=["train"], executor=ex)
    assert str(parallel.value) == str(serial.value)
    assert f"split 'train', situation 0: {MAX_REDRAWS + 1} draws in a row" in str(serial.value)
    assert len(ex.items) == 2 * (MAX_REDRAWS + 1)


def test_one_situation_is_the_one_build_worlds_builds(serial_worlds, suite, robot, tmp_path):
    """``inspect --situation`` and ``render`` build one situation: the same draw, the same goals,
    and from the cache directory they are given."""
    redrawn = max(serial_worlds["train"], key=lambda w: w.redraws)
    index = serial_worlds["train"].index(redrawn)
    one = build_world(suite, robot, "train", index, tmp_path)
    _assert_same({"train": [redrawn]}, {"train": [one]})
    assert len(list((tmp_path / "goalsets").glob("*.json"))) == redrawn.redraws + 1
    # a second call reads that cache: an entry altered there is what it returns
    entry = sorted((tmp_path / "goalsets").glob("*.json"), key=lambda f: f.stat().st_mtime)[-1]
    data = json.loads(entry.read_text())
    data["goals"] = data["goals"][:suite.task.goal_set.min_goals]
    entry.write_text(json.dumps(data))
    assert len(build_world(suite, robot, "train", index, tmp_path).goal_set.goals) == suite.task.goal_set.min_goals
