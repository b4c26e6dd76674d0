"""Paired comparisons of methods scored on the same situations (issue 15 items 1 and 5).

Every method of an experiment is scored on the same test situations, so two methods are compared
through their *paired* differences ``d_s = loss_a(s) − loss_b(s)`` over the situations ``s`` both
scored, not through two overlapping marginal intervals. A situation is identified by its content
key (``Situation.key()``, the SHA-256 of its geometry and start; in leaderboards its first
:data:`KEY_DIGITS` hex digits), so the same situation pairs up across replications and across two
runs of a suite, and two different situations never do.

For one pair this module reports the mean difference, a seeded percentile-bootstrap 95 % interval
of it (:func:`harness.evaluation.bootstrap_ci`, seeded by ``SeedSequence([seed, n])``) and the
two-sided Wilcoxon signed-rank p-value (``scipy.stats.wilcoxon``, zero differences dropped — the
``"wilcox"`` treatment; every difference zero gives ``p = 1``: nothing tells the two apart).

Rank groups (:func:`rank_groups`), Holm step-down at ``alpha`` (0.05):

1. among the methods still unranked, the *reference* is the one with the lowest mean loss over the
   shared situations (ties: the first in the given order);
2. every other unranked method is tested against the reference (Wilcoxon, paired over the shared
   situations); the p-values of this round are Holm-adjusted together;
3. the reference and every method whose adjusted p is at least ``alpha`` — not significantly
   different from the reference — form the next group (group 1 holds the best method and those
   indistinguishable from it);
4. repeat with the methods left until none is.

A method without scores (it failed) gets no group.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

KEY_DIGITS = 16  # hex digits of the situation key kept in leaderboard.json (64 bits: no collision in practice)
ALPHA = 0.05


@dataclass(frozen=True)
class Paired:
    """``a − b`` over the shared situations: mean, bootstrap interval, Wilcoxon p, count, win rate."""

    mean: float | None
    ci95: list[float] | None
    p: float | None
    n: int
    a_better: float | None = None  # share of shared situations where a's loss is lower than b's

    def as_dict(self) -> dict:
        return {"difference_mean": self.mean, "difference_ci95": self.ci95, "p": self.p, "n": self.n}


def situation_key(key: str) -> str:
    """The form a situation key takes in leaderboards (its first :data:`KEY_DIGITS` hex digits)."""
    return str(key)[:KEY_DIGITS]


def wilcoxon_p(differences: Sequence[float]) -> float | None:
    """Two-sided Wilcoxon signed-rank p of paired differences; 1 when all are zero, None without data."""
    from scipy.stats import wilcoxon

    d = np.asarray(differences, dtype=float)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return None
    if not np.any(d != 0.0):
        return 1.0
    return float(wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (family-wise error control), in the input order.

    Sorted ascending, ``p_(i)`` becomes ``max_{j ≤ i} min(1, (m − j + 1) p_(j))``.
    """
    p = np.asarray(pvalues, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.maximum.accumulate(adjusted)
    out = np.empty(m)
    out[order] = adjusted
    return out.tolist()


def shared(a: Mapping[str, float], b: Mapping[str, float]) -> list[str]:
    """The situation keys both ``a`` and ``b`` scored with a finite loss, in ``a``'s order."""
    return [k for k, v in a.items() if k in b and _finite(v) and _finite(b[k])]


def _finite(v) -> bool:
    return v is not None and np.isfinite(float(v))


def paired(a: Mapping[str, float], b: Mapping[str, float], n_boot: int, seed: int) -> Paired:
    """Paired comparison of two methods' per-situation losses (``a − b``; lower loss is better)."""
    from harness.evaluation import bootstrap_ci

    keys = shared(a, b)
    if not keys:
        return Paired(None, None, None, 0)
    d = np.array([float(a[k]) - float(b[k]) for k in keys])
    return Paired(float(d.mean()), bootstrap_ci(d, n_boot, seed), wilcoxon_p(d), len(keys),
                  float(np.mean(d < 0)))


def _mean_over(losses: Mapping[str, float], keys: Sequence[str]) -> float:
    return float(np.mean([float(losses[k]) for k in keys])) if keys else float("inf")


def rank_groups(methods: Mapping[str, Mapping[str, float]], alpha: float = ALPHA) -> dict[str, int | None]:
    """Rank group of every method (the rule in the module docstring); ``None`` for unscored ones.

    ``methods``: label -> {situation key: loss}, in the order ties are broken.
    """
    groups: dict[str, int | None] = {label: None for label in methods}
    left = [label for label, losses in methods.items() if any(_finite(v) for v in losses.values())]
    group = 1
    while left:
        keys = [k for k in methods[left[0]] if all(k in methods[m] and _finite(methods[m][k]) for m in left)
                and _finite(methods[left[0]][k])]
        means = [_mean_over(methods[m], keys) for m in left]
        reference = left[int(np.argmin(means))]
        others = [m for m in left if m != reference]
        ps = []
        for m in others:
            p = wilcoxon_p([float(methods[m][k]) - float(methods[reference][k]) for k in keys])
            ps.append(1.0 if p is None else p)
        adjusted = holm(ps) if ps else []
        members = [reference] + [m for m, q in zip(others, adjusted) if q >= alpha]
        for m in members:
            groups[m] = group
        left = [m for m in left if m not in members]
        group += 1
    return groups


def win_rates(methods: Mapping[str, Mapping[str, float]], alpha: float = ALPHA
              ) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Method × method paired win rates and Holm-significance over every ordered pair.

    Returns the labels, ``W[i, j]`` = share of the situations both scored where method i's loss is
    strictly lower than j's (NaN on the diagonal or without shared situations), and ``S[i, j]`` =
    True when the Wilcoxon test of the pair is significant at ``alpha`` after Holm adjustment over
    all unordered pairs.
    """
    labels = [m for m, losses in methods.items() if any(_finite(v) for v in losses.values())]
    n = len(labels)
    W = np.full((n, n), np.nan)
    S = np.zeros((n, n), dtype=bool)
    pairs, ps = [], []
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            keys = shared(methods[labels[i]], methods[labels[j]])
            if not keys:
                continue
            d = np.array([float(methods[labels[i]][k]) - float(methods[labels[j]][k]) for k in keys])
            W[i, j] = float(np.mean(d < 0))
            if i < j:
                p = wilcoxon_p(d)
                pairs.append((i, j))
                ps.append(1.0 if p is None else p)
    for (i, j), q in zip(pairs, holm(ps) if ps else []):
        S[i, j] = S[j, i] = q < alpha
    return labels, W, S
