"""Leaderboards: ``leaderboard.json`` (schema 1, docs/design.md §6), its Markdown and CSV forms.

``leaderboard.json`` is a contract users' scripts and CI depend on; its JSON Schema lives in
``harness/schemas/leaderboard.schema.json`` and every written leaderboard is validated against it.

Fields added by issue 15 (schema 1 is only extended):

* per row: ``per_situation`` ({situation key: loss over min %}, keys the first 16 hex digits of
  ``Situation.key()``, scored situations only, every replication pooled), ``rank_group`` (the Holm
  rank groups of :mod:`harness.stats`), ``paired_vs_best`` (``reference``, ``difference_mean``,
  ``difference_ci95``, ``p``, ``p_holm``, ``n``: this row minus the experiment's best row over the
  shared situations) and, with replications, ``replications`` (``n``, ``mean``, ``std`` of the
  per-replication mean losses, ``per_replication``: one entry per replication);
* per experiment: ``variant_comparisons`` (per learner with both variants: data-efficient minus
  vanilla, ``difference_mean``, ``difference_ci95``, ``p``, ``n``, ``data_efficient_better``) and
  ``excluded_no_collision_free`` (test situations without a usable run, per replication summed);
* ``dataset.replications`` (N).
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
from harness import stats
from harness.evaluation import ExperimentResult, MethodResult, mean_loss, summarize

SCHEMA_VERSION = 1
DECIMALS = 6  # keeps the file diff-stable across platforms without losing anything a reader uses


def significant(p: float | None, digits: int = 3) -> float | None:
    """A p-value rounded to ``digits`` significant digits (not decimals: small p stay readable)."""
    if p is None or not math.isfinite(float(p)):
        return None
    return float(f"{float(p):.{digits}g}")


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


def per_situation(choices: pd.DataFrame) -> dict[str, float]:
    """{situation key: loss} of the scored situations (the situation id when a table has no key)."""
    scored = choices.loc[~choices["excluded"].astype(bool)]
    keys = scored["situation_key"] if "situation_key" in scored else pd.Series([""] * len(scored), index=scored.index)
    out: dict[str, float] = {}
    for key, sid, loss in zip(keys, scored["situation_id"], scored["loss_over_min_pct"]):
        out[stats.situation_key(key) if isinstance(key, str) and key else str(sid)] = float(loss)
    return out


def replication_summary(results: list[MethodResult]) -> dict[str, Any]:
    """Mean ± standard deviation (ddof 1) across replications of the per-replication mean loss."""
    means = [mean_loss(r.choices) if len(r.choices) else float("nan") for r in results]
    finite = [m for m in means if math.isfinite(m)]
    return {
        "n": len(results),
        "mean": float(np.mean(finite)) if finite else None,
        "std": float(np.std(finite, ddof=1)) if len(finite) > 1 else None,
        "per_replication": [
            {"replication": k, "loss_mean": m, "n_test_situations": int((~r.choices["excluded"].astype(bool)).sum())
             if len(r.choices) else 0, "hyperparameters": r.hyperparameters}
            for k, (r, m) in enumerate(zip(results, means))
        ],
    }


def leaderboard_row(result: MethodResult, n_boot: int, seed: int,
                    replications: list[MethodResult] | None = None) -> dict[str, Any]:
    """One method's row: docs/design.md §6 fields, then ``failed_choices``, ``excluded_situations``,
    ``per_situation`` and (more than one replication) ``replications``."""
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
        "per_situation": per_situation(result.choices) if len(result.choices) else {},
        "sees_test_outcomes": bool(result.sees_test_outcomes),
    }
    if replications and len(replications) > 1:
        row["replications"] = replication_summary(replications)
    if result.error:
        row["error"] = result.error
    return jsonable(row)


def _row_label(row: Mapping[str, Any]) -> str:
    return row["method"] + (f" ({row['variant']})" if row["variant"] else "")


def add_paired_statistics(entry: dict[str, Any], n_boot: int, seed: int) -> None:
    """``rank_group`` and ``paired_vs_best`` on every row, ``variant_comparisons`` on the entry."""
    rows = entry["rows"]
    # a method that saw the test outcomes (the oracle) is a bound: not ranked, never the reference
    ranked = [r for r in rows if not r.get("sees_test_outcomes")]
    losses = {_row_label(r): r.get("per_situation") or {} for r in ranked}
    groups = {_row_label(r): None for r in rows} | stats.rank_groups(losses)
    scored = [r for r in ranked if groups[_row_label(r)] is not None]
    best = scored[0] if scored else None  # rows are sorted by mean loss
    others = [r for r in scored if r is not best]
    tests = {_row_label(r): stats.paired(losses[_row_label(r)], losses[_row_label(best)], n_boot, seed)
             for r in others}
    ps = [t.p if t.p is not None else 1.0 for t in tests.values()]
    holm = dict(zip(tests, stats.holm(ps))) if ps else {}
    for r in rows:
        label = _row_label(r)
        r["rank_group"] = groups[label]
        if label in tests:
            r["paired_vs_best"] = jsonable({"reference": _row_label(best), **tests[label].as_dict(),
                                            "p_holm": holm[label]})
            # p-values keep their significant digits (jsonable rounds to decimals, which would
            # print a p of 1e-12 as 0)
            r["paired_vs_best"]["p"] = significant(tests[label].p)
            r["paired_vs_best"]["p_holm"] = significant(holm[label])
    comparisons = variant_comparisons(rows, n_boot, seed)
    entry["variant_comparisons"] = jsonable(comparisons)
    for out, raw in zip(entry["variant_comparisons"], comparisons):
        out["p"] = raw["p"]                       # already rounded to significant digits


def variant_comparisons(rows: list[Mapping[str, Any]], n_boot: int, seed: int) -> list[dict[str, Any]]:
    """Data-efficient minus vanilla, paired over the shared situations, for every learner with both."""
    by = {(r["method"], r["variant"]): r for r in rows}
    out = []
    for (method, variant), de in by.items():
        vanilla = by.get((method, "vanilla"))
        if variant != "data_efficient" or vanilla is None:
            continue
        t = stats.paired(de.get("per_situation") or {}, vanilla.get("per_situation") or {}, n_boot, seed)
        better = t.p is not None and t.p < stats.ALPHA and t.mean is not None and t.mean < 0
        out.append({"method": method, **t.as_dict(), "data_efficient_better": bool(better)})
        out[-1]["p"] = significant(t.p)
    return out


def _sort_key(row: Mapping[str, Any]) -> tuple:
    mean = row["loss_over_min_pct"]["mean"]
    return (mean is None, mean if mean is not None else 0.0, row["method"], row["variant"] or "")


def experiment_entry(result: ExperimentResult, n_boot: int, seed: int) -> dict[str, Any]:
    per_rep = [[r.methods[i] for r in result.replications] for i in range(len(result.methods))] \
        if len(result.replications) > 1 else [None] * len(result.methods)
    rows = sorted((leaderboard_row(m, n_boot, seed, reps) for m, reps in zip(result.methods, per_rep)),
                  key=_sort_key)
    entry: dict[str, Any] = {"name": result.name, "rows": rows}
    if result.similarity is not None:
        entry["similarity"] = jsonable(result.similarity)
    entry["excluded_no_collision_free"] = int(result.excluded_no_collision_free)
    add_paired_statistics(entry, n_boot, seed)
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
               "failed_choices", "excluded_situations", "fit_s", "choose_ms", "hyperparameters",
               "rank_group", "diff_vs_best_mean", "diff_vs_best_ci95_low", "diff_vs_best_ci95_high",
               "diff_vs_best_p", "diff_vs_best_p_holm", "replications_n", "replications_mean", "replications_std")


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
                **_paired_columns(row),
            })
    return pd.DataFrame(out, columns=list(CSV_COLUMNS))


def _paired_columns(row: Mapping[str, Any]) -> dict[str, Any]:
    """The issue-15 CSV columns of one row (empty where a leaderboard predates them)."""
    pv = row.get("paired_vs_best") or {}
    ci = pv.get("difference_ci95") or [None, None]
    reps = row.get("replications") or {}
    return {"rank_group": row.get("rank_group"), "diff_vs_best_mean": pv.get("difference_mean"),
            "diff_vs_best_ci95_low": ci[0], "diff_vs_best_ci95_high": ci[1], "diff_vs_best_p": pv.get("p"),
            "diff_vs_best_p_holm": pv.get("p_holm"), "replications_n": reps.get("n", 1),
            "replications_mean": reps.get("mean"), "replications_std": reps.get("std")}


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _p(value: Any) -> str:
    if value is None:
        return "–"
    return f"{value:.2g}" if value >= 1e-3 else f"{value:.1e}"


def _paired_cell(r: Mapping[str, Any]) -> str:
    pv = r.get("paired_vs_best")
    if not pv or pv.get("difference_mean") is None:
        return "reference" if r.get("rank_group") == 1 and r.get("paired_vs_best") is None else "–"
    ci = pv.get("difference_ci95")
    ci_text = f" [{ci[0]:+.2f}, {ci[1]:+.2f}]" if ci else ""
    return f"{pv['difference_mean']:+.2f}{ci_text}, p {_p(pv.get('p'))} (Holm {_p(pv.get('p_holm'))})"


def _replication_cell(r: Mapping[str, Any]) -> str:
    reps = r.get("replications")
    if not reps:
        return ""
    per = ", ".join(_fmt(e.get("loss_mean")) for e in reps.get("per_replication", []))
    return f" | {_fmt(reps.get('mean'))} ± {_fmt(reps.get('std'))} ({per})"


def markdown_table(rows: list[Mapping[str, Any]]) -> str:
    with_reps = any(r.get("replications") for r in rows)
    head = ("| group | method | variant | loss over min % (mean) | median | 95 % CI | Δ vs best (paired) % [95 % CI], p "
            "| best goal | collision free | n | failed | hyper-parameters | fit s | choose ms |")
    if with_reps:
        head += " mean ± std over replications (each) |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        loss = r["loss_over_min_pct"]
        ci = loss.get("ci95")
        ci_text = f"[{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "–"
        hp = ", ".join(f"{k}={v}" for k, v in sorted(r["hyperparameters"].items())) or "–"
        reps = _replication_cell(r) if with_reps else ""
        if with_reps and not reps:
            reps = " | –"
        lines.append(
            f"| {'bound' if r.get('sees_test_outcomes') else _fmt(r.get('rank_group'))} | {r['method']} | {r['variant'] or '–'} | {_fmt(loss['mean'])} "
            f"| {_fmt(loss['median'])} | {ci_text} | {_paired_cell(r)} "
            f"| {_fmt(r['best_goal_rate'])} | {_fmt(r['collision_free_rate'])} | {r['n_test_situations']} "
            f"| {r.get('failed_choices', 0)} | {hp.replace('|', '/')} | {_fmt(r['fit_s'], 3)} "
            f"| {_fmt(r['choose_ms'], 3)}{reps} |"
        )
    return "\n".join(lines)


def variant_lines(comparisons: list[Mapping[str, Any]]) -> list[str]:
    """One line per learner: data-efficient minus vanilla, paired over the same situations."""
    out = []
    for c in comparisons:
        if c.get("difference_mean") is None:
            out.append(f"- {c['method']}: no shared situations")
            continue
        ci = c.get("difference_ci95")
        ci_text = f" [{ci[0]:+.2f}, {ci[1]:+.2f}]" if ci else ""
        verdict = ("data-efficient better" if c.get("data_efficient_better")
                   else "vanilla better" if (c.get("p") or 1.0) < 0.05 and c["difference_mean"] > 0
                   else "no significant difference")
        out.append(f"- {c['method']}: data-efficient − vanilla {c['difference_mean']:+.2f} pp{ci_text}, "
                   f"Wilcoxon p {_p(c.get('p'))}, n {c['n']}: {verdict}")
    return out


def noise_floor_line(ds: Mapping[str, Any]) -> str | None:
    """The optimizer's own noise (``dataset.noise_floor_pct``), when the run measured it."""
    nf = ds.get("noise_floor_pct")
    if not isinstance(nf, Mapping):
        return None
    def g(v: Any) -> str:
        return f"{v:.3g}" if isinstance(v, (int, float)) else "–"

    return (f"Optimizer noise floor (relative final-cost difference from a perturbed start, %): median "
            f"{g(nf.get('median'))}, 90th percentile {g(nf.get('p90'))}, over {nf.get('n', '–')} "
            "re-solved (situation, goal) pairs — paired differences below it are optimizer noise.")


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
        "a failed or colliding chosen run counts as the situation's worst collision-free goal.  ",
        "Group: Holm rank groups at 0.05 (group 1: the best method and those a paired Wilcoxon test "
        "cannot tell from it; then the same on the rest). Δ vs best: paired difference to the best row "
        "over the same test situations, seeded bootstrap 95 % interval, Wilcoxon p (Holm-adjusted). "
        "A method that sees the test outcomes (the oracle) is a bound, not ranked."
        + (f"  \nReplications: {ds['replications']} (every split redrawn per replication; statistics pool "
           "their situations)." if int(ds.get("replications") or 1) > 1 else ""),
    ]
    floor = noise_floor_line(ds)
    if floor:
        parts += ["", floor]
    for exp in board["experiments"]:
        title = f"## {exp['name']}"
        if exp.get("similarity") is not None:
            title += f" (similarity {exp['similarity']})"
        parts += ["", title, "", markdown_table(exp["rows"])]
        if exp.get("variant_comparisons"):
            parts += ["", "Data-efficient vs vanilla (paired over the same test situations):", "",
                      *variant_lines(exp["variant_comparisons"])]
        if exp.get("excluded_no_collision_free"):
            parts += ["", f"{exp['excluded_no_collision_free']} test situation(s) without a collision-free run "
                          "were excluded from every method's score."]
        failed = [r for r in exp["rows"] if r.get("error")]  # a failed method's row has no scores: say why
        if failed:
            parts.append("")
            for r in failed:
                label = r["method"] + (f" ({r['variant']})" if r.get("variant") else "")
                why = (str(r["error"]).strip().splitlines() or ["failed"])[-1]
                parts.append(f"- **{label} failed**: {why.replace('|', '/')}")
    return "\n".join(parts) + "\n"
