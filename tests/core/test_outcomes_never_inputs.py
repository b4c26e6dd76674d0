"""Outcomes can never be inputs (issue 16 item 2): feature columns and outcome columns are disjoint
by construction, at registration, in the learner columns, and at choose time."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from harness import hookimpl
from harness.api import OUTCOME_COLUMNS, Feature, Learner
from harness.checks import check_learner, synthetic_goal_table
from harness.errors import BadInputError, PluginLoadError
from harness.evaluation import MethodRun, evaluate_experiment
from harness.features import domain_adapt
from harness.plugins import PluginManager


class CostFeature(Feature):
    columns = ("start_goal_distance", "cost")

    def compute(self, context):
        raise AssertionError("never built")


class _Registers:
    @hookimpl
    def harness_register_features(self, register):
        register("leaky", CostFeature)


def test_a_feature_declaring_an_outcome_column_is_refused_at_registration():
    pm = PluginManager()
    with pytest.warns(RuntimeWarning, match="declares the reserved column"):
        pm.register_module(_Registers(), name="leaky_module")
    assert "leaky" not in pm.registry["features"]
    assert pm.modules[-1].status == "broken"


def test_a_strict_manager_refuses_it_loudly():
    with pytest.raises(PluginLoadError, match="'cost'.*outcome and identity columns can never be features"):
        PluginManager(strict=True).register_module(_Registers(), name="leaky_module")


def test_outcome_columns_cannot_be_learner_columns_even_past_validation():
    table = synthetic_goal_table(4, seed=1)
    for col in ("cost", "status", "run_key", "collision_free"):
        with pytest.raises(BadInputError, match=f"'{col}' cannot be learner columns"):
            domain_adapt(table.frame, ["x0", col], "train")


def test_the_available_columns_message_offers_no_outcome():
    table = synthetic_goal_table(4, seed=1)
    with pytest.raises(BadInputError) as info:
        domain_adapt(table.frame, ["x0", "nope"], "train")
    available = str(info.value).split("available columns: ", 1)[1]
    offered = {c.strip() for c in available.split(",")}
    assert offered.isdisjoint(OUTCOME_COLUMNS) and "x0" in offered


class PeeksAtCost(Learner):
    """Fits honestly, then reads the true cost of the rows it is choosing among."""

    variants = (None,)

    def __init__(self, variant=None):
        self.variant = variant

    def fit(self, table):
        self.n_ = len(table.frame)
        return self

    def score(self, table):
        return table.cost  # the outcome: not there at choose time


def test_a_learner_reading_cost_while_choosing_fails_loudly_and_only_itself():
    train = synthetic_goal_table(8, seed=2)
    test = synthetic_goal_table(5, split="test", seed=3)
    experiment = SimpleNamespace(name="main", similarity=None, goal_counts=None)
    from harness_plugins.learners.baselines import Oracle

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = evaluate_experiment(
            experiment, [(PeeksAtCost, MethodRun("peeks", None)), (Oracle, MethodRun("oracle", None))],
            train, None, test, None, seed=0)
    peeks, oracle = result.methods
    assert peeks.error is not None and "KeyError" in peeks.error and "cost" in peeks.error
    assert peeks.hyperparameters == {}  # it scored with nothing, so it shows nothing
    assert oracle.error is None and np.allclose(oracle.choices["loss_over_min_pct"].dropna(), 0.0)


def test_check_learner_reports_a_learner_that_reads_outcomes_while_choosing():
    with pytest.raises(AssertionError, match="outcome columns"):
        check_learner(PeeksAtCost)
