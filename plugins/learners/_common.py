"""Pieces shared by the built-in learners: training costs, truncation, per-situation grouping.

Not a plugin (it registers nothing). Every learner sees training costs through :func:`clean_costs`,
so failed optimizer runs are handled the same way everywhere:

* a run whose ``status`` is in :data:`harness.api.FAILED_STATUSES`, whose cost is NaN/inf, or whose
  final trajectory collides (``collision_free`` false, when the column exists) gets the worst
  successful cost of its situation (it is at least as bad a choice as the worst goal that worked);
* a training situation in which every run failed carries no information about which goal is better
  and is left out.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from harness.api import FAILED_STATUSES, GoalTable, Learner

# pandas and scikit-learn are imported where a fit uses them: `harness validate` imports this module
# (every learner's base) but never fits, and the two cost it 0.4 s and 1.5 s (issue 19 item 2).
if TYPE_CHECKING:
    from collections.abc import Sequence

    import pandas as pd
    from sklearn.preprocessing import StandardScaler


def situation_codes(situation_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integer code per row (situations numbered in order of first appearance) and the ids."""
    import pandas as pd

    codes, uniques = pd.factorize(pd.Series(situation_ids), sort=False)
    return codes.astype(np.intp), np.asarray(uniques)


def failed_mask(table: GoalTable) -> np.ndarray:
    """Rows whose run failed: a failed status, a cost that is not a finite number, or a collision."""
    import pandas as pd

    frame = table.frame
    if "cost" not in frame.columns:
        raise ValueError("the training table has no 'cost' column: fit needs the optimizer outcomes")
    cost = pd.to_numeric(frame["cost"], errors="coerce").to_numpy(dtype=float)
    failed = ~np.isfinite(cost)
    if "status" in frame.columns:
        failed |= frame["status"].isin(FAILED_STATUSES).to_numpy()
    if "collision_free" in frame.columns:  # a colliding run is a failure (issue 14 item 2)
        free = frame["collision_free"].map(lambda v: str(v).strip().lower() in ("true", "1", "yes"))
        failed |= ~free.to_numpy(dtype=bool)
    return failed


def clean_costs(table: GoalTable, failed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Training costs with failed runs replaced, and the rows of usable situations.

    Parameters
    ----------
    table : GoalTable
    failed : (N,) bool, optional
        ``failed_mask(table)``, when the caller has it already (the oracle needs it too).

    Returns
    -------
    cost : (N,) float
        The run's cost; a failed run gets its situation's worst successful cost; NaN in situations
        where every run failed.
    keep : (N,) bool
        True for rows of situations with at least one successful run.
    """
    import pandas as pd

    if failed is None:
        failed = failed_mask(table)
    cost = pd.to_numeric(table.frame["cost"], errors="coerce").to_numpy(dtype=float)
    codes, uniques = situation_codes(table.situation_ids)
    worst = np.full(len(uniques), -np.inf)
    np.maximum.at(worst, codes[~failed], cost[~failed])
    usable = np.isfinite(worst)
    keep = usable[codes]
    out = np.where(failed, worst[codes], cost)
    out[~keep] = np.nan
    return out, keep


def situation_minimum(cost: np.ndarray, codes: np.ndarray, n_groups: int) -> np.ndarray:
    """Per-row minimum cost of the row's situation."""
    best = np.full(n_groups, np.inf)
    np.minimum.at(best, codes, cost)
    return best[codes]


def truncate_costs(cost: np.ndarray, quantile: float) -> tuple[np.ndarray, float]:
    """Paper §3.2.3b: clip the training costs at their ``quantile`` (over all training rows).

    ``quantile = 1`` keeps every cost (the threshold is the largest one).
    """
    if not 0.0 < quantile <= 1.0:
        raise ValueError(f"truncate_quantile must be in (0, 1], got {quantile!r}")
    threshold = float(np.quantile(cost, quantile))
    return np.minimum(cost, threshold), threshold


def padded_index(codes: np.ndarray, n_groups: int) -> np.ndarray:
    """(S, G_max) matrix of row positions per situation, padded with -1 (for batched argmins)."""
    order = np.argsort(codes, kind="stable")
    counts = np.bincount(codes, minlength=n_groups)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(codes)) - np.repeat(starts, counts)
    index = np.full((n_groups, int(counts.max(initial=0))), -1, dtype=np.intp)
    index[codes[order], slot] = order
    return index


def fit_scaler(X: np.ndarray) -> StandardScaler:
    """Standardise with training statistics; a constant column is only centred."""
    from sklearn.preprocessing import StandardScaler

    return StandardScaler().fit(X)


def standardise(scaler: StandardScaler, X: np.ndarray) -> np.ndarray:
    """``scaler.transform(X)`` for a float64 matrix, bit for bit, without its input validation.

    StandardScaler subtracts ``mean_`` and then divides by ``scale_``; its checks cost ~0.3 ms a
    call, and learners standardise once per situation they score.
    """
    return (X - scaler.mean_) / scaler.scale_


class GoalLearner(Learner):
    """Common checks of the built-in learners: variant, feature columns, finite features."""

    def _check_variant(self) -> None:
        if self.variant not in self.variants:
            raise ValueError(
                f"{type(self).__name__}: unknown variant {self.variant!r}; "
                f"choose one of {', '.join(map(repr, self.variants))}"
            )

    def _fit_features(self, table: GoalTable) -> np.ndarray:
        """Record the feature columns (fitted state) and return the training feature matrix."""
        self._check_variant()
        if len(table.frame) == 0:
            raise ValueError(f"{type(self).__name__}: cannot fit on an empty table")
        self.feature_columns_ = tuple(table.feature_columns)
        self.n_features_in_ = len(self.feature_columns_)
        return self._checked_X(table)

    def _features(self, table: GoalTable) -> np.ndarray:
        """Feature matrix of rows to score; the columns must be the ones fit saw."""
        if not hasattr(self, "feature_columns_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted: call fit(table) first")
        if tuple(table.feature_columns) != self.feature_columns_:
            raise ValueError(
                f"{type(self).__name__} was fitted on columns {list(self.feature_columns_)} "
                f"but asked to score columns {list(table.feature_columns)}"
            )
        return self._checked_X(table)

    def _checked_X(self, table: GoalTable) -> np.ndarray:
        X = table.X  # a situation offered to a whole grid caches its matrix (harness.evaluation)
        if not np.isfinite(X).all():
            bad = [c for c, ok in zip(table.feature_columns, np.isfinite(X).all(axis=0)) if not ok]
            raise ValueError(f"{type(self).__name__}: non-finite values in feature column(s) {bad}")
        return X


class CostRegressor(GoalLearner):
    """Argmin regression (paper §3.2.3): predict each goal's final cost, choose the lowest.

    The vanilla variant fits the costs as they are; the data-efficient variant clips them at the
    ``truncate_quantile`` quantile of all training costs (§3.2.3b) so the fit spends itself on telling
    good goals from mediocre ones rather than on the magnitude of the outliers. ``score`` is the
    predicted (truncated, for the data-efficient variant) cost, which the report plots (Fig. 6).
    """

    predicts_cost = True
    # Used when the data-efficient variant is built without a validated threshold.
    default_truncate_quantile = 0.7

    @classmethod
    def validation_criterion(cls, variant):
        """The truncation threshold is chosen as the paper did (Fig. 6 right): by the fit error on the
        low- and medium-cost validation examples, not by the final loss; the vanilla variant's
        grid (if any) by the validation loss over min."""
        return "low_cost_fit_error" if variant == "data_efficient" else "loss_over_min"

    def _targets(self, table: GoalTable) -> tuple[np.ndarray, np.ndarray]:
        """Training features and (possibly truncated) costs; sets ``threshold_``."""
        X = self._fit_features(table)
        cost, keep = clean_costs(table)
        if not keep.any():
            raise ValueError(f"{type(self).__name__}: every training run failed; nothing to fit")
        X, cost = X[keep], cost[keep]
        quantile = self._truncate_quantile()
        if quantile is None:
            self.threshold_ = float("inf")
            return X, cost
        y, self.threshold_ = truncate_costs(cost, quantile)
        return X, y

    def fit_signature(self) -> tuple:
        """The class and its parameters, the data-efficient variant at ``truncate_quantile = 1`` as
        the vanilla variant: clipping the costs at the largest one changes none (the same targets,
        bit for bit), so the two fits are one model; ``threshold_`` alone differs, and no score
        reads it."""
        params = self.get_params(deep=False)  # scikit-learn left unimported in the driver (harness.api)
        if self.variant == "data_efficient" and self._truncate_quantile() == 1.0:
            params.update(variant="vanilla", truncate_quantile=None)
        return (type(self).__module__, type(self).__qualname__, tuple(sorted((k, repr(v)) for k, v in params.items())))

    def _truncate_quantile(self) -> float | None:
        q: Any = getattr(self, "truncate_quantile", None)
        if self.variant == "vanilla":
            if q is not None:
                raise ValueError(
                    f"{type(self).__name__}: the vanilla variant fits untruncated costs (paper §3.2.3a); "
                    f"truncate_quantile={q!r} needs variant='data_efficient'"
                )
            return None
        return self.default_truncate_quantile if q is None else float(q)
