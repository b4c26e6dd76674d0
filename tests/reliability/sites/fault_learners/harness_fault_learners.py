"""Test-only learners for the reliability tests (a real plugin distribution: see ``../README.md``).

``raise_in_fit``  raises inside ``fit``: a learner plugin failing inside ``harness run``.
``pick_failed``   sees the outcomes (like the oracle) and picks a goal whose run failed whenever the
                  situation has one (else the costliest goal): the worst a method can do, so a
                  failed choice must show up in the leaderboard's ``failed_choices`` and its mean.
"""

from __future__ import annotations

import numpy as np

from harness import hookimpl
from harness.api import FAILED_STATUSES, Choice, Learner


class RaiseInFit(Learner):
    variants = (None,)

    def __init__(self, variant=None):
        self.variant = variant

    def fit(self, table):
        raise RuntimeError("injected learner fault in fit")

    def score(self, table):
        return np.zeros(len(table.frame))


class PickFailed(Learner):
    variants = (None,)
    needs_outcomes = True

    def __init__(self, variant=None):
        self.variant = variant

    def fit(self, table):
        return self

    def score(self, table):
        frame = table.frame
        cost = frame["cost"].to_numpy(dtype=float)
        failed = frame["status"].isin(list(FAILED_STATUSES)).to_numpy() | ~np.isfinite(cost)
        # lower is better: a failed run first, then the costliest successful one
        return np.where(failed, -np.inf, -np.nan_to_num(cost, nan=0.0))

    def choose(self, table, rng):
        return Choice(row=int(np.argmin(self.score(table))), note="a failed run if there is one")


@hookimpl
def harness_register_learners(register):
    register("raise_in_fit", RaiseInFit)
    register("pick_failed", PickFailed)
