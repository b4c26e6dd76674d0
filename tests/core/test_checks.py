"""check_optimizer and check_feature (issue 16 item 4): every built-in passes, broken plugins are
caught with the rule they break, and the README's and the example package's plugins pass too."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.api import Feature, Optimizer, OptimizerResult
from harness.checks import check_feature, check_learner, check_optimizer, example_problem
from harness.plugins import get_plugin_manager
from harness.suite import _accepted_parameters

REPO = Path(__file__).resolve().parents[2]
CHEAP = {"max_iterations": 10, "n_waypoints": 16}  # a few iterations keep the check fast


def _registered(kind: str) -> list[str]:
    return get_plugin_manager(lazy=False).names(kind)


@pytest.mark.parametrize("name", _registered("optimizers"))
def test_every_builtin_optimizer_passes_check_optimizer(name):
    factory = get_plugin_manager().get("optimizers", name).factory
    accepted = (_accepted_parameters(factory) or (list(CHEAP), []))[0]
    check_optimizer(factory, {k: v for k, v in CHEAP.items() if k in accepted},
                    goal_set=True if "goalset" in name else None)


@pytest.mark.parametrize("name", _registered("features"))
def test_every_builtin_feature_passes_check_feature(name):
    columns = check_feature(get_plugin_manager().get("features", name).factory)
    assert columns and all(v.ndim == 1 for v in columns.values())


# ------------------------------------------------------------------------------ broken optimizers
class StraightLine(Optimizer):
    """A correct optimizer that does not optimise: the straight line, costed by its smoothness."""

    name = "straight_line"
    version = "1"

    def __init__(self, n_waypoints=8):
        self.n_waypoints = n_waypoints

    def _line(self, problem):
        s = np.linspace(0.0, 1.0, self.n_waypoints)[:, None]
        return (1 - s) * problem.start + s * problem.goal

    def _result(self, traj, prior, obstacle, cost=None, **kw):
        values = dict(trajectory=traj, cost=prior + obstacle if cost is None else cost, cost_prior=prior,
                      cost_obstacle=obstacle, status="converged", iterations=0, wall_s=0.0, goal=traj[-1].copy(),
                      collision_free=True)
        values.update(kw)
        return OptimizerResult(**values)

    def solve(self, problem, init=None):
        traj = self._line(problem) if init is None else np.array(init, dtype=float)
        return self._result(traj, float(0.5 * np.sum(np.diff(traj, axis=0) ** 2)) + 1e-3, 0.01)


class CostIsNotTheSum(StraightLine):
    def solve(self, problem, init=None):
        r = super().solve(problem, init)
        r.cost = r.cost_prior  # forgets the obstacle term
        return r


class WrongLength(StraightLine):
    def solve(self, problem, init=None):
        r = super().solve(problem, init)
        r.trajectory = r.trajectory[:-1]
        r.goal = r.trajectory[-1].copy()
        return r


class MovesTheStart(StraightLine):
    def solve(self, problem, init=None):
        problem.start[0] += 0.1
        return super().solve(problem, init)


class Noisy(StraightLine):
    def solve(self, problem, init=None):
        r = super().solve(problem, init)
        r.trajectory = r.trajectory.copy()
        r.trajectory[1:-1] += np.random.default_rng().normal(scale=1e-3, size=r.trajectory[1:-1].shape)
        return r


class StoresAltered(StraightLine):
    def __init__(self, n_waypoints=8):
        self.n_waypoints = int(n_waypoints) * 2


@pytest.mark.parametrize("cls, message", [
    (CostIsNotTheSum, "must equal cost_prior + cost_obstacle"),
    (WrongLength, "expected (n_waypoints, n_dof) = (8, 7)"),
    (MovesTheStart, "solve modified problem.start"),
    (Noisy, "not deterministic"),
    (StoresAltered, "__init__ must only store its keyword arguments"),
])
def test_check_optimizer_catches(cls, message):
    with pytest.raises(AssertionError, match=re.escape(message)):
        check_optimizer(cls, goal_set=False)


def test_check_optimizer_accepts_a_correct_one_and_example_problem_is_real():
    check_optimizer(StraightLine, goal_set=False)
    problem = example_problem()
    assert problem.region is not None and problem.robot.n_dof == problem.start.shape[0] == 7
    assert problem.scene.signed_distance(problem.robot.sphere_centers(problem.goal)).shape == (
        len(problem.robot.sphere_radius),)


# ------------------------------------------------------------------------------ broken features
class Reach(Feature):
    """Straight-line joint distance from the start to each goal."""

    columns = ("reach",)

    def compute(self, context):
        return {"reach": np.linalg.norm(context.straight_lines[:, -1] - context.straight_lines[:, 0], axis=1)}


class ReservedName(Reach):
    columns = ("cost",)

    def compute(self, context):
        return {"cost": super().compute(context)["reach"]}


class OneValueShort(Reach):
    def compute(self, context):
        return {"reach": super().compute(context)["reach"][:-1]}


class ByPosition(Reach):
    def compute(self, context):
        return {"reach": np.arange(len(context.goal_set.goals), dtype=float)}


class ChangesTheLines(Reach):
    def compute(self, context):
        context.straight_lines[:, 1:-1] = 0.0
        return super().compute(context)


class Undeclared(Reach):
    def compute(self, context):
        return {**super().compute(context), "extra": np.zeros(len(context.goal_set.goals))}


@pytest.mark.parametrize("cls, message", [
    (ReservedName, "are reserved"),
    (OneValueShort, "expected one value per goal"),
    (ByPosition, "is not per goal"),
    (ChangesTheLines, "compute modified context.straight_lines"),
    (Undeclared, "does not declare"),
])
def test_check_feature_catches(cls, message):
    with pytest.raises(AssertionError, match=re.escape(message)):
        check_feature(cls)


def test_check_feature_accepts_a_correct_one():
    assert check_feature(Reach)["reach"].min() > 0


# ------------------------------------------------------------------------------ the documented examples
def _readme_plugin_code() -> str:
    text = (REPO / "README.md").read_text()
    section = text.split("## Writing a plugin", 1)[1].split("\n## ", 1)[0]
    (code,) = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    return code


def test_the_readme_example_learner_passes_check_learner(tmp_path, monkeypatch):
    import importlib

    from harness.api import Learner

    (tmp_path / "readme_plugin.py").write_text(_readme_plugin_code())  # a real module: the check pickles
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("readme_plugin")
    try:
        learners = [v for v in vars(module).values()
                    if isinstance(v, type) and issubclass(v, Learner) and v.__module__ == "readme_plugin"]
        assert learners, "the README's plugin example defines no learner"
        for cls in learners:
            assert check_learner(cls) == list(cls.variants)
    finally:
        sys.modules.pop("readme_plugin", None)


def test_the_example_package_plugins_pass_their_checks(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "examples" / "harness-plugin-example"))
    import harness_plugin_example as example

    try:
        assert check_learner(example.KnnCostRegressor) == ["vanilla", "data_efficient"]
        assert check_feature(example.JointLimitMargin)["joint_limit_margin"].min() >= 0.0
    finally:
        sys.modules.pop("harness_plugin_example", None)


def test_the_example_world_is_solved_once_for_many_checks():
    from harness.checks import _goal_set

    _goal_set.cache_clear()
    for _ in range(3):
        check_feature(Reach)
    assert _goal_set.cache_info().misses == 1  # IK once; a plugin author's many checks reuse it
