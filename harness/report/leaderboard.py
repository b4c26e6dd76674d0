"""Leaderboards: ``leaderboard.json`` (schema 1, DESIGN §6), its Markdown and CSV forms.

``leaderboard.json`` is a contract users' scripts and CI depend on; its JSON Schema lives in
``harness/schemas/leaderboard.schema.json`` and every written leaderboard is validated against it.
"""

from __future__ import annotations

import json
import math
import subprocess
from datetime import datetime, timezone
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pandas as pd

import harness
from harness.evaluation import ExperimentResult, MethodResult, summarize

SCHEMA_VERSION = 1
DECIMALS = 6  # keeps the file diff-stable across platforms without losing anything a reader uses


def jsonable(value: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays unwrapped, non-finite floats become ``null``."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return round(v, DECIMALS) if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


@lru_cache(maxsize=1)
def load_schema() -> dict:
    """The leaderboard JSON Schema shipped with the package."""
    text = resources.files("harness").joinpath("schemas/leaderboard.schema.json").read_text("utf-8")
    return json.loads(text)


def validate_leaderboard(board: Any) -> None:
    """Raise :class:`jsonschema.ValidationError` unless ``board`` is a schema-1 leaderboard."""
    import jsonschema

    jsonschema.validate(board, load_schema(), format_checker=jsonschema.FormatChecker())


def git_version(path: str | Path | None = None) -> str:
    """``git describe --always --dirty`` of the harness checkout, else ``"unknown"``."""
    where = Path(path) if path is not None else Path(harness.__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", "-C", str(where), "describe", "--always", "--dirty", "--tags"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    text = out.stdout.strip()
    return text if out.returncode == 0 and text else "unknown"


def utc_now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def leaderboard_row(result: MethodResult, n_boot: int, seed: int) -> dict[str, Any]:
    """One method's row: DESIGN §6 fields, then ``failed_choices`` and ``excluded_situations``."""
    s = summarize(result.choices, n_boot, seed)
    row = {
        "method": result.method,
        "variant": result.variant,
        "loss_over_min_pct": s["loss_over_min_pct"],
        "best_goal_rate": s["best_goal_rate"],
        "collision_free_rate": s["collision_free_rate"],
        "n_test_situations": s["n_test_situations"],
        "hyperparameters": result.hyperparameters,
        "fit_s": max(0.0, float(result.fit_s)),
        "choose_ms": s["choose_ms"],
        "failed_choices": s["failed_choices"],
        "excluded_situations": s["excluded_situations"],
    }
    if result.error:
        row["error"] = result.error
    return jsonable(row)


def _sort_key(row: Mapping[str, Any]) -> tuple:
    mean = row["loss_over_min_pct"]["mean"]
    return (mean is None, mean if mean is not None else 0.0, row["method"], row["variant"] or "")


def experiment_entry(result: ExperimentResult, n_boot: int, seed: int) -> dict[str, Any]:
    rows = sorted((leaderboard_row(m, n_boot, seed) for m in result.methods), key=_sort_key)
    entry: dict[str, Any] = {"name": result.name, "rows": rows}
    if result.similarity is not None:
        entry["similarity"] = jsonable(result.similarity)
    return entry


def build_leaderboard(suite_name: str, experiments: Iterable[ExperimentResult], dataset: Mapping[str, Any],
                      n_boot: int, seed: int, created: str | None = None, git: str | None = None) -> dict:
    """The ``leaderboard.json`` document (validated before it is returned)."""
    ds = dict(dataset)
    board = {
        "schema": SCHEMA_VERSION,
        "suite": suite_name,
        "harness_version": harness.__version__,
        "git": git or git_version(),
        "created": created or utc_now(),
        "dataset": jsonable({
            "situations": {str(k): int(v) for k, v in dict(ds.get("situations", {})).items()},
            "optimizer_runs": int(ds.get("optimizer_runs", 0)),
            "cached_runs": int(ds.get("cached_runs", 0)),
            "wall_s": float(ds.get("wall_s", 0.0)),
            **{k: v for k, v in ds.items() if k not in ("situations", "optimizer_runs", "cached_runs", "wall_s")},
        }),
        "experiments": [experiment_entry(e, n_boot, seed) for e in experiments],
    }
    validate_leaderboard(board)
    return board


# --------------------------------------------------------------------------------------------
# Tables for people and spreadsheets
# --------------------------------------------------------------------------------------------
CSV_COLUMNS = ("experiment", "method", "variant", "loss_mean_pct", "loss_median_pct", "loss_ci95_low",
               "loss_ci95_high", "best_goal_rate", "collision_free_rate", "n_test_situations",
               "failed_choices", "excluded_situations", "fit_s", "choose_ms", "hyperparameters")


def leaderboard_frame(board: Mapping[str, Any]) -> pd.DataFrame:
    """One flat row per (experiment, method, variant), the order of ``leaderboard.json``."""
    out = []
    for exp in board["experiments"]:
        for row in exp["rows"]:
            loss = row["loss_over_min_pct"]
            ci = loss.get("ci95") or [None, None]
            out.append({
                "experiment": exp["name"], "method": row["method"], "variant": row["variant"] or "",
                "loss_mean_pct": loss["mean"], "loss_median_pct": loss["median"],
                "loss_ci95_low": ci[0], "loss_ci95_high": ci[1],
                "best_goal_rate": row["best_goal_rate"], "collision_free_rate": row["collision_free_rate"],
                "n_test_situations": row["n_test_situations"], "failed_choices": row.get("failed_choices", 0),
                "excluded_situations": row.get("excluded_situations", 0), "fit_s": row["fit_s"],
                "choose_ms": row["choose_ms"],
                "hyperparameters": json.dumps(row["hyperparameters"], sort_keys=True),
            })
    return pd.DataFrame(out, columns=list(CSV_COLUMNS))


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(rows: list[Mapping[str, Any]]) -> str:
    head = ("| method | variant | loss over min % (mean) | median | 95 % CI | best goal | collision free "
            "| n | failed | hyper-parameters | fit s | choose ms |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        loss = r["loss_over_min_pct"]
        ci = loss.get("ci95")
        ci_text = f"[{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "–"
        hp = ", ".join(f"{k}={v}" for k, v in sorted(r["hyperparameters"].items())) or "–"
        lines.append(
            f"| {r['method']} | {r['variant'] or '–'} | {_fmt(loss['mean'])} | {_fmt(loss['median'])} | {ci_text} "
            f"| {_fmt(r['best_goal_rate'])} | {_fmt(r['collision_free_rate'])} | {r['n_test_situations']} "
            f"| {r.get('failed_choices', 0)} | {hp.replace('|', '/')} | {_fmt(r['fit_s'], 3)} "
            f"| {_fmt(r['choose_ms'], 3)} |"
        )
    return "\n".join(lines)


def leaderboard_markdown(board: Mapping[str, Any]) -> str:
    """``leaderboard.md``: one table per experiment, rows sorted by mean loss over min."""
    ds = board["dataset"]
    splits = ", ".join(f"{k} {v}" for k, v in ds["situations"].items())
    parts = [
        f"# Leaderboard: {board['suite']}",
        "",
        f"harness {board['harness_version']} (git {board['git']}), created {board['created']}.  ",
        f"Situations: {splits}; optimizer runs {ds['optimizer_runs']} ({ds['cached_runs']} cached), "
        f"{ds['wall_s']:.1f} s.",
        "",
        "Loss over min = 100 (U_chosen − U_min) / U_min per test situation (lower is better); "
        "a failed chosen run counts as the situation's worst goal.",
    ]
    for exp in board["experiments"]:
        title = f"## {exp['name']}"
        if exp.get("similarity") is not None:
            title += f" (similarity {exp['similarity']})"
        parts += ["", title, "", markdown_table(exp["rows"])]
    return "\n".join(parts) + "\n"
