"""Baselines without learning or without a goal model (paper §4, docs/design.md §5). They have no variants.

* ``random`` — a uniformly random collision-free goal (the paper's no-learning baseline), reported as
  its exact expectation: the mean loss over its candidate goals, no draw (issue 15 item 4);
* ``random_draw`` — the same choice drawn once per situation with the seeded generator;
* ``nearest_neighbour`` — the closest training situation by descriptor; the optimizer is run in the
  test situation from that situation's best final trajectory (§4.1);
* ``nearest_neighbour_goal`` — the same neighbour, but reuse only its best goal (yaw);
* ``oracle`` — the best goal, from the test outcomes (0 % loss by definition);
* ``shortest_distance`` and ``cheapest_straight_line`` — argmin of one feature.

Heuristics read the raw feature value (``raw_<column>`` when domain adaptation kept one, else the
column itself); the per-situation order is the same either way, since domain adaptation only
rescales a column within a situation and standardisation is increasing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from harness_plugins.learners._common import clean_costs, failed_mask, situation_codes

from harness import hookimpl
from harness.api import Choice, GoalTable, Learner

if TYPE_CHECKING:  # pandas is imported where a table is read: `harness validate` reads none
    import pandas as pd


def raw_column(frame: pd.DataFrame, column: str) -> np.ndarray:
    """The untransformed values of a feature column: ``raw_<column>`` if present, else ``column``."""
    import pandas as pd

    for name in (f"raw_{column}", column):
        if name in frame.columns:
            return pd.to_numeric(frame[name], errors="coerce").to_numpy(dtype=float)
    raise ValueError(f"the goal table has no column {column!r} (nor raw_{column}); columns: {list(frame.columns)}")


def _lowest(values: np.ndarray) -> int:
    """Position of the smallest value, NaN counting as worst, first on ties."""
    return int(np.argmin(np.where(np.isnan(values), np.inf, values)))


class Baseline(Learner):
    """A method without variants: ``variant`` must be None."""

    variants = (None,)

    def _check_variant(self) -> None:
        if self.variant is not None:
            raise ValueError(f"{type(self).__name__} is a baseline without variants; got variant={self.variant!r}")


class RandomGoal(Baseline):
    """A goal uniformly at random among the collision-free ones, scored as its exact expectation.

    ``choose`` returns ``Choice(probabilities=...)``: equal weight on every candidate row, so the
    core scores the expected loss over the candidates (each candidate whose run failed or collides
    counting as the worst collision-free goal), with no sampling noise. :class:`RandomDraw`
    (``random_draw``) draws one candidate with the caller's seeded ``rng`` instead.

    Every goal of a goal set already has a collision-free IK solution (colliding ones are dropped
    when the set is built), so all rows are eligible; among them the rows whose raw
    ``free_column`` value is 0 — by default ``goal_obstacle_cost``: the goal keeps at least the
    clearance ε from every obstacle — are preferred when the column exists and any row has it.
    ``free_column=None`` draws among all rows.

    Attributes
    ----------
    uses_free_column_ : bool
        Whether the training table had ``free_column`` (choose falls back to all rows otherwise).
    """

    def __init__(self, variant: None = None, free_column: str | None = "goal_obstacle_cost", random_state: int = 0):
        self.variant = variant
        self.free_column = free_column
        self.random_state = random_state

    def fit(self, table: GoalTable) -> RandomGoal:
        self._check_variant()
        self.uses_free_column_ = self.free_column is not None and (
            self.free_column in table.frame.columns or f"raw_{self.free_column}" in table.frame.columns
        )
        return self

    def _preferred(self, rows: GoalTable) -> np.ndarray:
        if not self.uses_free_column_:
            return np.ones(len(rows.frame), dtype=bool)
        free = raw_column(rows.frame, self.free_column) <= 0.0
        return free if free.any() else np.ones(len(rows.frame), dtype=bool)

    def score(self, rows: GoalTable) -> np.ndarray:
        return np.where(self._preferred(rows), 0.0, 1.0)

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        preferred = self._preferred(rows)
        p = preferred / preferred.sum()
        return Choice(probabilities=p, note=f"expectation over {int(preferred.sum())} goals")


class RandomDraw(RandomGoal):
    """One goal drawn uniformly (with the caller's seeded ``rng``) among :class:`RandomGoal`'s candidates."""

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        candidates = np.flatnonzero(self._preferred(rows))
        return Choice(row=int(rng.choice(candidates)), note=f"uniform among {len(candidates)} goals")


class _NearestSituation(Baseline):
    """Shared part of the nearest-neighbour baselines: the training situations' descriptors
    (standardised with training statistics) and their best runs."""

    def __init__(self, variant: None = None, random_state: int = 0):
        self.variant = variant
        self.random_state = random_state

    def _fit_situations(self, table: GoalTable) -> np.ndarray:
        """Fit the neighbour index; returns the row (in ``table``) of each situation's best run."""
        self._check_variant()
        columns = table.descriptor_columns
        if not columns:
            raise ValueError(f"{type(self).__name__} needs the situation descriptor columns desc_* in the table")
        cost, keep = clean_costs(table)
        if not keep.any():
            raise ValueError(f"{type(self).__name__}: every training run failed; no best trajectory to reuse")
        codes, uniques = situation_codes(table.situation_ids)
        # Failed runs were given their situation's worst cost, so they are never the best unless tied.
        order = np.lexsort((np.arange(len(cost)), np.where(keep, cost, np.inf), codes))
        first = np.ones(len(order), dtype=bool)
        first[1:] = codes[order][1:] != codes[order][:-1]
        best_rows = order[first]
        best_rows = best_rows[keep[best_rows]]
        D = table.frame[columns].to_numpy(dtype=float)[best_rows]
        self.descriptor_columns_ = tuple(columns)
        self.descriptor_mean_ = D.mean(axis=0)
        scale = D.std(axis=0)
        self.descriptor_scale_ = np.where(scale > 1e-12, scale, 1.0)
        self.descriptors_ = (D - self.descriptor_mean_) / self.descriptor_scale_
        self.situations_ = np.asarray(uniques[codes[best_rows]])
        frame = table.frame
        self.best_yaw_index_ = frame["yaw_index"].to_numpy()[best_rows]
        self.best_yaw_ = frame["yaw"].to_numpy(dtype=float)[best_rows]
        self.best_cost_ = cost[best_rows]
        return best_rows

    def nearest(self, rows: GoalTable) -> int:
        """Index (into the fitted situations) of the training situation closest to ``rows``'."""
        if not hasattr(self, "descriptors_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted: call fit(table) first")
        missing = [c for c in self.descriptor_columns_ if c not in rows.frame.columns]
        if missing:
            raise ValueError(f"{type(self).__name__}: descriptor column(s) {missing} missing from the rows")
        d = rows.matrix(self.descriptor_columns_)[0]
        z = (d - self.descriptor_mean_) / self.descriptor_scale_
        return int(np.argmin(np.sum((self.descriptors_ - z) ** 2, axis=1)))


class NearestNeighbour(_NearestSituation):
    """Paper §4.1: reuse the best final trajectory of the nearest training situation.

    Situations are compared by their descriptor ``desc_*`` (start, target, clutter summary),
    standardised with the training situations' statistics, Euclidean distance, first on ties. The
    choice is ``Choice(init_trajectory=...)``: the core runs the optimizer in the test situation from
    that trajectory, so its result is scored like any other and can even beat the per-goal minimum.

    Attributes
    ----------
    trajectories_ : list of (T, n) arrays
        Best final trajectory of every fitted training situation (loaded at fit time).
    run_keys_ : array of str
    """

    def fit(self, table: GoalTable) -> NearestNeighbour:
        if table.trajectory is None:
            raise ValueError("NearestNeighbour needs table.trajectory to load the training trajectories")
        if "run_key" not in table.frame.columns:
            raise ValueError("NearestNeighbour needs the training table's run_key column")
        best_rows = self._fit_situations(table)
        self.run_keys_ = table.frame["run_key"].to_numpy()[best_rows]
        self.trajectories_ = [np.array(table.trajectory(str(key)), dtype=float) for key in self.run_keys_]
        return self

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        k = self.nearest(rows)
        return Choice(
            init_trajectory=self.trajectories_[k].copy(),
            note=f"best trajectory of {self.situations_[k]} (run {self.run_keys_[k]}, yaw_index {self.best_yaw_index_[k]})",
        )


class NearestNeighbourGoal(_NearestSituation):
    """Reuse the nearest training situation's best goal: the row with its ``yaw_index`` if the test
    goal set has it, else the row whose yaw is circularly closest to its yaw."""

    def fit(self, table: GoalTable) -> NearestNeighbourGoal:
        self._fit_situations(table)
        return self

    def score(self, rows: GoalTable) -> np.ndarray:
        return self._score_from(rows, self.nearest(rows))

    def _score_from(self, rows: GoalTable, k: int) -> np.ndarray:
        yaw = rows.frame["yaw"].to_numpy(dtype=float)
        distance = np.abs(np.angle(np.exp(1j * (yaw - self.best_yaw_[k]))))
        same = rows.frame["yaw_index"].to_numpy() == self.best_yaw_index_[k]
        return np.where(same, -1.0, distance)  # an exact yaw_index match wins over any angle

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        k = self.nearest(rows)  # once: the score needs the same neighbour
        row = _lowest(self._score_from(rows, k))
        return Choice(row=row, note=f"best yaw_index {self.best_yaw_index_[k]} of {self.situations_[k]}")


class Oracle(Baseline):
    """The goal with the lowest final cost in the test situation (needs the outcomes; 0 % loss).

    Failed and colliding runs are never chosen while the situation has a usable one (a failed run's
    cleaned cost ties with the worst usable one, and a tie must not pick it)."""

    needs_outcomes = True

    def __init__(self, variant: None = None, random_state: int = 0):
        self.variant = variant
        self.random_state = random_state

    def fit(self, table: GoalTable) -> Oracle:
        self._check_variant()
        self.n_train_rows_ = len(table.frame)
        return self

    def score(self, rows: GoalTable) -> np.ndarray:
        failed = failed_mask(rows)
        cost, keep = clean_costs(rows, failed)
        return np.where(keep & ~failed, cost, np.inf)

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        return Choice(row=_lowest(self.score(rows)), note="lowest final cost")


class _ColumnHeuristic(Baseline):
    """Choose the goal with the smallest raw value of one feature column."""

    column = ""

    def __init__(self, variant: None = None, random_state: int = 0):
        self.variant = variant
        self.random_state = random_state

    def fit(self, table: GoalTable) -> _ColumnHeuristic:
        self._check_variant()
        raw_column(table.frame, self.column)  # fail at fit, not at the first choice
        self.column_ = self.column
        return self

    def score(self, rows: GoalTable) -> np.ndarray:
        return raw_column(rows.frame, self.column)

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        return Choice(row=_lowest(self.score(rows)), note=f"lowest {self.column}")


class ShortestDistance(_ColumnHeuristic):
    """The goal closest to the start in configuration space (``start_goal_distance``)."""

    column = "start_goal_distance"


class CheapestStraightLine(_ColumnHeuristic):
    """The goal whose straight line from the start has the lowest obstacle cost."""

    column = "straight_line_obstacle_cost"


@hookimpl
def harness_register_learners(register):
    register("random", RandomGoal)
    register("random_draw", RandomDraw)
    register("nearest_neighbour", NearestNeighbour)
    register("nearest_neighbour_goal", NearestNeighbourGoal)
    register("oracle", Oracle)
    register("shortest_distance", ShortestDistance)
    register("cheapest_straight_line", CheapestStraightLine)
