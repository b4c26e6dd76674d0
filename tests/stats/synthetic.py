"""Synthetic experiment results with known per-situation losses (for the stats and compare tests)."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from harness.evaluation import CHOICE_COLUMNS, ExperimentResult, MethodResult, pool_replications


def choices(losses: Sequence[float], keys: Sequence[str], replication: int = 0) -> pd.DataFrame:
    """A choices table whose scored situations have exactly these losses over min (%)."""
    rows = []
    for i, (loss, key) in enumerate(zip(losses, keys)):
        rows.append({
            "situation_id": f"test/{i}", "chosen_yaw_index": 0, "chosen_cost": 1.0 + loss / 100.0, "min_cost": 1.0,
            "loss_over_min_pct": float(loss), "best": loss <= 0.0, "collision_free": True, "status": "converged",
            "failed": False, "excluded": False, "choose_ms": 0.1, "run_wall_s": 0.01, "run_key": f"r{key}",
            "note": "", "situation_key": key, "replication": replication,
        })
    return pd.DataFrame(rows, columns=list(CHOICE_COLUMNS))


def keys(n: int, replication: int = 0) -> list[str]:
    """Distinct 64-hex-digit content keys, different per replication."""
    return [f"{i:012x}{replication:04x}" + "0" * 48 for i in range(n)]


def experiment(methods: Mapping[tuple[str, str | None], Sequence[float]], situation_keys: Sequence[str],
               name: str = "main", replication: int = 0) -> ExperimentResult:
    results = [MethodResult(method=m, variant=v, hyperparameters={}, validation_curve=[],
                            choices=choices(loss, situation_keys, replication), fit_s=0.0)
               for (m, v), loss in methods.items()]
    return ExperimentResult(name=name, similarity=None, methods=results)


def replicated(per_replication: Sequence[Mapping[tuple[str, str | None], Sequence[float]]], n: int,
               name: str = "main") -> ExperimentResult:
    """Pooled result of several replications, replication r's situations keyed ``keys(n, r)``."""
    return pool_replications([experiment(m, keys(n, r), name, r) for r, m in enumerate(per_replication)])


def shifted_losses(n: int, shift: float, seed: int = 0) -> np.ndarray:
    """Per-situation losses of a method that is ``shift`` worse than :func:`base_losses` plus noise."""
    return base_losses(n) + shift + np.random.default_rng(seed).normal(0.0, 1.0, n)


def base_losses(n: int) -> np.ndarray:
    return np.linspace(5.0, 25.0, n)
