"""Data contracts shared by the core and the plugins (DESIGN §4).

Everything a plugin receives or returns is defined here, so a third-party plugin needs nothing
else from the core. Shapes use ``n`` for the robot's degrees of freedom and ``T`` for waypoints.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Iterator

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator

if TYPE_CHECKING:  # the world model is imported lazily: pinocchio is slow to import
    from harness.world.goalset import GoalSet, GraspRegion
    from harness.world.robot import Robot
    from harness.world.scene import Scene
    from harness.world.situations import Situation

STATUSES = ("converged", "max_iterations", "diverged", "error", "crashed", "timeout", "collision")
FAILED_STATUSES = frozenset({"diverged", "error", "crashed", "timeout", "collision"})


# --------------------------------------------------------------------------------------------
# Optimizers
# --------------------------------------------------------------------------------------------
@dataclass
class Problem:
    """One trajectory optimisation problem.

    Attributes
    ----------
    robot, scene
        The world model (:mod:`harness.world`).
    start : (n,) array
        Fixed first configuration ξ[0].
    goal : (n,) array
        The goal configuration the straight-line initialisation ends at (fixed for CHOMP).
    region : GraspRegion or None
        The goal-set constraint h(ξ[T-1]) = 0 for Goal Set CHOMP; ``None`` means a fixed goal.
    """

    robot: "Robot"
    scene: "Scene"
    start: np.ndarray
    goal: np.ndarray
    region: "GraspRegion | None" = None


@dataclass
class OptimizerResult:
    """What an optimizer returns.

    ``trajectory`` has shape (T, n): row 0 is the start, row T-1 the final goal configuration.
    ``cost = cost_prior + cost_obstacle`` where ``cost_prior`` already includes the smoothness weight.
    """

    trajectory: np.ndarray
    cost: float
    cost_prior: float
    cost_obstacle: float
    status: str
    iterations: int
    wall_s: float
    goal: np.ndarray
    collision_free: bool
    message: str = ""
    cost_history: np.ndarray | None = None


class Optimizer(BaseEstimator):
    """Base class for optimizers (scikit-learn style: ``__init__`` only stores keyword parameters).

    Subclasses set ``name`` and ``version`` (part of every cache key) and implement ``solve``.
    """

    name: str = "optimizer"
    version: str = "0"

    def solve(self, problem: Problem, init: np.ndarray | None = None) -> OptimizerResult:
        raise NotImplementedError


# --------------------------------------------------------------------------------------------
# Features
# --------------------------------------------------------------------------------------------
@dataclass
class FeatureContext:
    """Everything a feature may look at for one situation: never the optimizer's results.

    ``straight_lines[i]`` is the (T, n) straight line from the start to ``goal_set.goals[i].q``.
    """

    situation: "Situation"
    robot: "Robot"
    scene: "Scene"
    goal_set: "GoalSet"
    straight_lines: np.ndarray


class Feature(BaseEstimator):
    """Base class for feature plugins: ``columns`` names what ``compute`` returns."""

    columns: tuple[str, ...] = ()

    def compute(self, context: FeatureContext) -> dict[str, np.ndarray]:
        raise NotImplementedError


# --------------------------------------------------------------------------------------------
# Learners
# --------------------------------------------------------------------------------------------
@dataclass
class GoalTable:
    """Rows of (situation, goal) pairs that a learner fits on or chooses from.

    ``frame`` columns: ``situation_id``, ``split``, ``yaw_index``, ``yaw``, the feature columns,
    descriptor columns ``desc_0..`` (situation descriptor, for nearest-neighbour methods), and, on
    training data only, ``cost``, ``status``, ``collision_free``, ``run_key``.
    ``trajectory(run_key)`` loads a stored final trajectory (training data only).
    """

    frame: pd.DataFrame
    feature_columns: tuple[str, ...]
    trajectory: Callable[[str], np.ndarray] | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def X(self) -> np.ndarray:
        return self.frame.loc[:, list(self.feature_columns)].to_numpy(dtype=float)

    @property
    def cost(self) -> np.ndarray:
        return self.frame["cost"].to_numpy(dtype=float)

    @property
    def situation_ids(self) -> np.ndarray:
        return self.frame["situation_id"].to_numpy()

    @property
    def descriptor_columns(self) -> list[str]:
        return [c for c in self.frame.columns if c.startswith("desc_")]

    def groups(self) -> Iterator[tuple[str, "GoalTable"]]:
        """One sub-table per situation, in order of first appearance."""
        for sid, sub in self.frame.groupby("situation_id", sort=False):
            yield sid, GoalTable(sub, self.feature_columns, self.trajectory, self.extras)

    def without_outcomes(self) -> "GoalTable":
        """The same rows with every optimizer outcome removed (what a learner sees at test time)."""
        hidden = [c for c in ("cost", "cost_prior", "cost_obstacle", "status", "collision_free",
                              "iterations", "wall_s", "run_key", "artifact") if c in self.frame.columns]
        return GoalTable(self.frame.drop(columns=hidden), self.feature_columns, None, self.extras)


@dataclass
class Choice:
    """A method's decision for one situation.

    Either ``row`` (position in the rows passed to ``choose``) — start the optimizer from the
    straight line to that goal — or ``init_trajectory`` (T, n): run the optimizer from it.
    """

    row: int | None = None
    init_trajectory: np.ndarray | None = None
    note: str = ""


class Learner(BaseEstimator):
    """Base class for learners and baselines (scikit-learn style).

    Class attributes
    ----------------
    variants : tuple
        ``("vanilla", "data_efficient")`` for the paper's learners, ``(None,)`` for baselines.
    needs_outcomes : bool
        True only for the oracle: ``choose`` then receives rows that still hold ``cost``.

    ``hyperparameter_grid(variant)`` returns ``{param: [values...]}`` that the core searches on the
    validation split (DESIGN §4: the core does the search, not each learner). ``score`` returns one
    number per row, lower is better; the default ``choose`` takes the lowest score.
    """

    variants: tuple[str | None, ...] = ("vanilla", "data_efficient")
    needs_outcomes: bool = False

    @classmethod
    def hyperparameter_grid(cls, variant: str | None) -> dict[str, list[Any]]:
        return {}

    def fit(self, table: GoalTable) -> "Learner":
        raise NotImplementedError

    def score(self, table: GoalTable) -> np.ndarray:
        raise NotImplementedError

    def choose(self, rows: GoalTable, rng: np.random.Generator) -> Choice:
        scores = np.asarray(self.score(rows), dtype=float)
        return Choice(row=int(np.argmin(scores)))
