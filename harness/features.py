"""The feature table and domain adaptation (paper §3.1, docs/design.md §5).

Features are computed from the situation, its goal set and the straight-line trajectories only,
never from an optimizer's result, so they exist before anything is optimised. The core knows no
particular feature: every column comes from a feature plugin (:class:`harness.api.Feature`).

The table has one row per (situation, kept goal)::

    situation_id, split, yaw_index, yaw, <plugin columns...>, desc_0 .. desc_k

``desc_*`` is the situation descriptor (:meth:`Situation.descriptor`) repeated on every row of the
situation, for nearest-neighbour methods. The pipeline joins it with the run table on
``(situation_id, yaw_index)``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from harness.api import ID_COLUMNS, OUTCOME_COLUMNS, RESERVED_PREFIXES, Feature, FeatureContext, reserved_column
from harness.errors import BadInputError

if TYPE_CHECKING:  # pandas is imported where a table is built: `harness validate` builds none (issue 19)
    import pandas as pd

    from harness.world.goalset import GoalSet
    from harness.world.robot import Robot
    from harness.world.scene import Scene
    from harness.world.situations import Situation


# Paper §3.1.2: the features whose scale differs most between scenes.
NORMALISED_COLUMNS = ("start_goal_distance", "straight_line_obstacle_cost")
# Below this a situation mean counts as zero (both normalised features are non-negative).
_ZERO_MEAN = 1e-12
# Relative size under which a training standard deviation counts as zero (a constant column).
_ZERO_STD = 1e-12


class Standardisation(Mapping):
    """``{column: (mean, std)}`` of the training split, read-only: what :func:`domain_adapt` keeps
    in ``frame.attrs["standardisation"]``.

    pandas deep-copies a frame's ``attrs`` into every frame and column taken from it, and the
    learners take a column of their tables tens of thousands of times per methods stage: a plain
    dict cost ~17 µs per column (three times the column itself; fig9_main: ~1 s of the driver's and
    workers' time per replication). Nothing here can change, so a copy is the mapping itself.
    """

    __slots__ = ("_stats",)

    def __init__(self, stats: Mapping[str, tuple[float, float]]):
        self._stats = {str(c): (float(mu), float(sd)) for c, (mu, sd) in stats.items()}

    def __getitem__(self, column: str) -> tuple[float, float]:
        return self._stats[column]

    def __iter__(self):
        return iter(self._stats)

    def __len__(self) -> int:
        return len(self._stats)

    def __repr__(self) -> str:
        return f"Standardisation({self._stats!r})"

    def __copy__(self) -> Standardisation:
        return self

    def __deepcopy__(self, memo) -> Standardisation:
        return self

    def __reduce__(self):
        return (Standardisation, (self._stats,))


# ---------------------------------------------------------------------------------------------
# Straight lines
# ---------------------------------------------------------------------------------------------
def straight_lines(start: np.ndarray, goals: np.ndarray, n_waypoints: int) -> np.ndarray:
    """The straight-line initial trajectories ξ̄ from ``start`` to every goal (paper §3).

    ξ̄_g[i] = ξ[0] + i / (T − 1) · (q_g − ξ[0]) for i = 0 .. T−1, so row 0 is the start and row
    T−1 the goal configuration, as an optimizer's trajectory (harness.api.OptimizerResult).

    Parameters
    ----------
    start : (n,) array
    goals : (n_goals, n) array
    n_waypoints : int
        T ≥ 2.

    Returns
    -------
    (n_goals, T, n) array
    """
    start = np.asarray(start, dtype=float)
    goals = np.asarray(goals, dtype=float)
    if start.ndim != 1:
        raise BadInputError(f"start must be a configuration vector, got shape {start.shape}")
    goals = goals.reshape(-1, start.shape[0]) if goals.size == 0 else goals
    if goals.ndim != 2 or goals.shape[1] != start.shape[0]:
        raise BadInputError(
            f"goals must have shape (n_goals, {start.shape[0]}) to match the start, got {goals.shape}"
        )
    if int(n_waypoints) != n_waypoints or n_waypoints < 2:
        raise BadInputError(f"a straight line needs at least 2 waypoints, got n_waypoints={n_waypoints}")
    s = np.linspace(0.0, 1.0, int(n_waypoints))
    lines = start[None, None, :] + s[None, :, None] * (goals - start)[:, None, :]
    # exact endpoints, free of rounding in the interpolation
    lines[:, 0] = start
    lines[:, -1] = goals
    return lines


# ---------------------------------------------------------------------------------------------
# Feature plugins
# ---------------------------------------------------------------------------------------------
def plugin_columns(feature_plugins: Sequence[tuple[str, Feature]]) -> list[str]:
    """Every column the plugins declare, in order; a name declared twice is an error."""
    owner: dict[str, str] = {}
    for name, plugin in feature_plugins:
        declared = getattr(plugin, "columns", None)
        if declared is None or isinstance(declared, str) or not all(isinstance(c, str) for c in declared):
            raise BadInputError(
                f"feature plugin {name!r} must declare `columns` as a tuple of column names, got {declared!r}"
            )
        for col in declared:
            _check_column_name(name, col)
            if col in owner:
                raise BadInputError(
                    f"feature column {col!r} is declared by both feature plugin {owner[col]!r} and {name!r}"
                )
            owner[col] = name
    return list(owner)


def reserved_column_message(plugin: str, col: str) -> str:
    return (f"feature plugin {plugin!r} declares column {col!r}, a name the harness reserves "
            f"(identity columns {', '.join(ID_COLUMNS)}; outcome columns {', '.join(OUTCOME_COLUMNS)}; "
            f"the prefixes {', '.join(RESERVED_PREFIXES)}): outcomes can never be features")


def _check_column_name(plugin: str, col: str) -> None:
    if reserved_column(col):
        raise BadInputError(reserved_column_message(plugin, col))


def _checked_values(plugin: str, col: str, values: Mapping, n_goals: int, situation_id: str,
                    yaw_index: np.ndarray) -> np.ndarray:
    where = f"feature plugin {plugin!r}, column {col!r}, situation {situation_id}"
    if col not in values:
        raise BadInputError(f"{where}: the value is missing (compute returned {sorted(values)})")
    try:
        arr = np.asarray(values[col], dtype=float)
    except (TypeError, ValueError) as exc:
        raise BadInputError(f"{where}: values are not numbers ({exc})") from None
    if arr.shape != (n_goals,):
        raise BadInputError(f"{where}: expected one value per goal, shape ({n_goals},), got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        shown = ", ".join(f"yaw_index {int(k)}: {v}" for k, v in zip(yaw_index[bad], arr[bad]))
        raise BadInputError(f"{where}: non-finite values ({shown})")
    return arr


# ---------------------------------------------------------------------------------------------
# The feature table
# ---------------------------------------------------------------------------------------------
def compute_situation_features(
    situation: "Situation",
    robot: "Robot",
    scene: "Scene",
    goal_set: "GoalSet",
    feature_plugins: Sequence[tuple[str, Feature]],
    n_waypoints: int,
) -> pd.DataFrame:
    """The feature rows of one situation: one row per kept goal, in the goal set's order.

    Every plugin sees the same :class:`~harness.api.FeatureContext` (the straight lines are built
    once). A value that is missing, of the wrong length, NaN or infinite raises
    :class:`~harness.errors.BadInputError` naming the plugin, the column and the situation; an
    exception inside a plugin propagates with a note saying which plugin and situation.
    """
    import pandas as pd

    columns = plugin_columns(feature_plugins)
    sid = situation.situation_id
    goals = list(goal_set.goals)
    n_goals = len(goals)
    q_goals = np.array([np.asarray(g.q, dtype=float) for g in goals]).reshape(n_goals, robot.n_dof)
    yaw_index = np.array([int(g.yaw_index) for g in goals], dtype=int)
    rows: dict[str, object] = {
        "situation_id": [sid] * n_goals,
        "split": [situation.split] * n_goals,
        "yaw_index": yaw_index,
        "yaw": np.array([float(g.yaw) for g in goals], dtype=float),
    }
    if n_goals:
        lines = straight_lines(np.asarray(situation.start, dtype=float), q_goals, n_waypoints)
        context = FeatureContext(situation=situation, robot=robot, scene=scene, goal_set=goal_set,
                                 straight_lines=lines)
        for name, plugin in feature_plugins:
            try:
                values = plugin.compute(context)
            except Exception as exc:
                exc.add_note(f"raised by feature plugin {name!r} on situation {sid}")
                raise
            if not isinstance(values, Mapping):
                raise BadInputError(
                    f"feature plugin {name!r}, situation {sid}: compute must return a dict of column -> "
                    f"array, got {type(values).__name__}"
                )
            undeclared = sorted(set(values) - set(plugin.columns))
            if undeclared:
                raise BadInputError(
                    f"feature plugin {name!r}, situation {sid}: returned columns it does not declare in "
                    f"`columns`: {', '.join(map(str, undeclared))}"
                )
            for col in plugin.columns:
                rows[col] = _checked_values(name, col, values, n_goals, sid, yaw_index)
    else:
        rows.update({col: np.zeros(0) for col in columns})
    descriptor = np.asarray(situation.descriptor(), dtype=float).ravel()
    for k, value in enumerate(descriptor):
        rows[f"desc_{k}"] = np.full(n_goals, value)
    return pd.DataFrame(rows)


def build_feature_table(
    items: Iterable[tuple["Situation", "Scene", "GoalSet"]],
    robot: "Robot",
    feature_plugins: Sequence[tuple[str, Feature]],
    n_waypoints: int,
) -> pd.DataFrame:
    """The feature table of many situations (rows concatenated in the order given).

    ``items`` yields ``(situation, scene, goal_set)``. Every situation must have a descriptor of
    the same length (they do for one robot); a mismatch is an error rather than a NaN column.
    """
    import pandas as pd

    frames: list[pd.DataFrame] = []
    desc_len: int | None = None
    first_sid = ""
    for situation, scene, goal_set in items:
        frame = compute_situation_features(situation, robot, scene, goal_set, feature_plugins, n_waypoints)
        n_desc = sum(c.startswith("desc_") for c in frame.columns)
        if desc_len is None:
            desc_len, first_sid = n_desc, situation.situation_id
        elif n_desc != desc_len:
            raise BadInputError(
                f"situation {situation.situation_id} has a descriptor of length {n_desc}, but situation "
                f"{first_sid} has {desc_len}: all situations of a table must share one robot"
            )
        frames.append(frame)
    if not frames:
        names = (*ID_COLUMNS, *plugin_columns(feature_plugins))
        return pd.DataFrame({c: pd.Series(dtype=float) for c in names})
    return pd.concat(frames, ignore_index=True)


# ---------------------------------------------------------------------------------------------
# Domain adaptation (paper §3.1.2)
# ---------------------------------------------------------------------------------------------
def domain_adapt(
    frame: pd.DataFrame,
    columns: Sequence[str],
    train_split: str | Sequence[str],
    enabled: bool = True,
    *,
    standardise: bool = True,
) -> tuple[pd.DataFrame, list[str]]:
    """Paper §3.1.2 domain adaptation, then standardisation with training statistics only.

    With ``enabled``:

    1. Within each situation s, ``start_goal_distance`` and ``straight_line_obstacle_cost`` (those of
       them in ``columns``) are divided by their situation mean:
       f̃_g = f_g / mean_{g' ∈ s} f_{g'}. Every situation then has mean 1 in these columns, so a
       learner compares goals, not scenes. Both are non-negative; where the mean is zero (every goal
       of the situation has the value 0, e.g. no straight line touches an obstacle) each goal gets 1,
       the value of a goal equal to its situation's mean.
    2. The situation means of the two raw values are appended as ``situation_mean_<column>``, so the
       learner still sees how hard the scene is.

    Then (``standardise``, also when ``enabled`` is False: the classical approach the paper
    contrasts with) every learner column x becomes (x − μ) / σ with μ, σ (population std) taken
    over the rows whose ``split`` is a training split only: validation and test rows never influence
    any value. A constant training column (σ = 0) is only centred.

    Every column in ``columns`` (and every appended mean) is also kept unchanged as ``raw_<column>``,
    for heuristics and the report. Normalisation uses the rows present, so select the goals a
    method considers before adapting.

    Parameters
    ----------
    frame : DataFrame
        Feature table (:func:`build_feature_table`), optionally joined with outcomes.
    columns : list of str
        The feature columns the learners use (``features.columns`` of the suite).
    train_split : str or list of str
        The split(s) whose rows give the standardisation statistics.
    enabled : bool
        Apply steps 1 and 2 (``features.domain_adaptation`` of the suite).
    standardise : bool
        Standardise the learner columns.

    Returns
    -------
    frame : DataFrame
        A new frame (the input is not modified); ``frame.attrs["standardisation"]`` holds
        ``{column: (mean, std)}`` of the training split (a read-only :class:`Standardisation`).
    learner_columns : list of str
        ``columns`` followed by the appended situation-mean columns.
    """
    import pandas as pd

    columns = list(columns)
    outcomes = [c for c in columns if reserved_column(c)]
    if outcomes:
        # the table may hold the experience's outcomes; a learner column named like one would
        # overwrite it (and standardise the cost every score is computed from)
        raise BadInputError(
            f"column(s) {', '.join(map(repr, outcomes))} cannot be learner columns: identity and outcome "
            f"columns ({', '.join(OUTCOME_COLUMNS)}) are never features"
        )
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        available = [c for c in frame.columns if not reserved_column(c)]
        raise BadInputError(
            f"feature column(s) {', '.join(map(repr, missing))} not in the feature table; "
            f"available columns: {', '.join(available) or '(none)'}"
        )
    duplicated = sorted({c for c in columns if columns.count(c) > 1})
    if duplicated:
        raise BadInputError(f"feature column(s) listed twice: {', '.join(duplicated)}")
    already = [c for c in columns if f"raw_{c}" in frame.columns]
    if already:
        raise BadInputError(
            f"the table is already adapted (raw_{already[0]} exists); adapt the raw feature table once"
        )
    for c in ("situation_id", "split"):
        if c not in frame.columns:
            raise BadInputError(f"the feature table has no {c!r} column")
    for c in columns:
        values = pd.to_numeric(frame[c], errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(values)
        if bad.any():
            sids = pd.unique(frame.loc[bad, "situation_id"])
            raise BadInputError(
                f"feature column {c!r} has missing or non-finite values in situation(s) "
                f"{', '.join(map(str, sids[:5]))}{' ...' if len(sids) > 5 else ''}"
            )

    train = [train_split] if isinstance(train_split, str) else list(train_split)
    is_train = frame["split"].isin(train).to_numpy()
    if standardise and not is_train.any():
        present = ", ".join(map(str, pd.unique(frame["split"]))) or "(none)"
        raise BadInputError(
            f"no rows of the training split {', '.join(train)} in the feature table "
            f"(splits present: {present})"
        )

    out = frame.copy()
    learner_columns = list(columns)
    for c in columns:
        out[f"raw_{c}"] = frame[c].astype(float)
    if enabled:
        for c in NORMALISED_COLUMNS:
            if c not in columns:
                continue
            raw = frame[c].astype(float)
            mean = raw.groupby(frame["situation_id"], sort=False).transform("mean")
            nonzero = mean.abs() > _ZERO_MEAN
            out[c] = np.where(nonzero, raw / mean.where(nonzero, 1.0), 1.0)
            mean_col = f"situation_mean_{c}"
            out[mean_col] = mean.to_numpy()
            out[f"raw_{mean_col}"] = mean.to_numpy()
            learner_columns.append(mean_col)
    stats: dict[str, tuple[float, float]] = {}
    if standardise:
        for c in learner_columns:
            x = out[c].to_numpy(dtype=float)
            mu = float(x[is_train].mean())
            sd = float(x[is_train].std())
            if not sd > _ZERO_STD * max(1.0, abs(mu)):
                sd = 1.0
            out[c] = (x - mu) / sd
            stats[c] = (mu, sd)
    out.attrs["standardisation"] = Standardisation(stats)
    return out, learner_columns
