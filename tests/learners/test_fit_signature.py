"""A learner's ``fit_signature`` promises that two configurations fit one model (harness/api.py):
the methods stage then fits them once. The cost regressors declare their data-efficient variant at
``truncate_quantile = 1`` the same fit as the vanilla one; these tests hold them to it."""

from __future__ import annotations

import numpy as np
import pytest

from harness.api import learner_fit_signature, learner_variants
from harness.checks import synthetic_goal_table
from harness.plugins import get_plugin_manager

REGRESSORS = {"linear_regression": {}, "gaussian_process": {}, "neural_net": {"hidden_size": 8, "max_iter": 30}}


@pytest.mark.parametrize("name", sorted(REGRESSORS))
def test_the_data_efficient_variant_truncating_at_the_largest_cost_is_the_vanilla_fit(name):
    factory = get_plugin_manager().get("learners", name).factory
    params = REGRESSORS[name]
    vanilla = factory(variant="vanilla", **params)
    twin = factory(variant="data_efficient", truncate_quantile=1.0, **params)
    other = factory(variant="data_efficient", truncate_quantile=0.7, **params)
    assert learner_fit_signature(vanilla) == learner_fit_signature(twin) != learner_fit_signature(other)
    if "random_state" in vanilla.get_params():  # any other parameter is another model
        assert learner_fit_signature(vanilla) != learner_fit_signature(factory(variant="vanilla", random_state=1, **params))
    train = synthetic_goal_table(30, n_features=6, noise=0.05, seed=1)
    test = synthetic_goal_table(8, n_features=6, noise=0.05, seed=2, split="test")
    a, b = vanilla.fit(train).score(test), twin.fit(train).score(test)
    assert a.tobytes() == b.tobytes()  # the same model, bit for bit
    assert not np.array_equal(a, other.fit(train).score(test))  # and truncating below the largest cost is not


def test_a_learner_without_the_member_shares_no_fit():
    class Plain:
        def fit(self, table):
            return self

    assert learner_fit_signature(Plain()) is None
    for name in ("svm", "ioc", "ranking", "random", "oracle", "nearest_neighbour"):
        factory = get_plugin_manager().get("learners", name).factory
        variant = learner_variants(factory)[0]
        assert learner_fit_signature(factory(variant=variant) if variant else factory()) is None
