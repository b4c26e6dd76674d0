"""The optional members the core reads through harness/api.py, with their defaults (the table in
its docstring): an optimizer's parameters for the cache key, and what a plugin's own result type may
leave out."""

from __future__ import annotations

import numpy as np

from harness.api import OptimizerResult, optimizer_params, result_extras


class _Bare:
    """A result type of a plugin's own, with only what every run needs."""

    trajectory = np.zeros((2, 7))
    cost = cost_prior = 1.0
    cost_obstacle = 0.0
    status, iterations, collision_free = "converged", 3, True


def test_a_result_without_the_optional_members_gets_their_defaults():
    assert result_extras(_Bare()) == {"message": "", "goal": None, "wall_s": None, "cost_history": None}
    full = OptimizerResult(np.zeros((2, 7)), 1.0, 1.0, 0.0, "converged", 3, 0.25, np.ones(7), True,
                           message="stopped", cost_history=np.array([2.0, 1.0]))
    extras = result_extras(full)
    assert extras["message"] == "stopped" and extras["wall_s"] == 0.25
    assert np.array_equal(extras["goal"], np.ones(7)) and np.array_equal(extras["cost_history"], [2.0, 1.0])


def test_the_cache_key_takes_every_parameter_or_falls_back_to_the_given_ones():
    from harness_plugins.optimizers.goalset_chomp import GoalSetChomp

    every = optimizer_params(GoalSetChomp(max_iterations=5), {"max_iterations": 5})
    assert every["max_iterations"] == 5 and "collision_clearance" in every  # the defaults too

    class Raising:
        def get_params(self, deep=True):
            raise TypeError("not scikit-learn style")

    assert optimizer_params(object(), {"a": 1}) == {"a": 1}
    assert optimizer_params(Raising(), {"b": 2}) == {"b": 2}
