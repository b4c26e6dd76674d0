"""The paper's figures from our data (matplotlib, Agg; object API, no pyplot global state).

Each builder returns a :class:`matplotlib.figure.Figure`, or ``None`` when the suite did not
produce its data — a figure is left out rather than drawn empty.

* Fig. 9 left  — loss over min per method, vanilla (transparent) beside data-efficient (solid),
  95 % bootstrap intervals as error bars;
* Fig. 9 right — cost of the chosen goal vs the true minimum against the number of goals offered;
* Fig. 8       — loss over min against how different training is from test, learners vs random;
* Fig. 4       — polar plot of final cost against the goal's yaw for one situation, best goal a
  green star, worst red, with the best/worst bar graph;
* Fig. 6       — actual vs predicted cost without and with truncation, the validation criterion
  (the low/medium-cost fit error for the regressors) against the truncation threshold;
* ``paired_<experiment>.png`` — method × method paired win rates (share of the shared test
  situations where the row's method loses less than the column's), ``*`` where the paired Wilcoxon
  test is significant after Holm over all pairs (issue 15 item 1);
* ``validation_<experiment>.png`` — every method's validation search: its criterion against the
  grid combination, the chosen one marked (issue 15 item 3).
"""

from __future__ import annotations

import io
import math
import re
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from harness.api import FAILED_STATUSES
from harness.evaluation import ExperimentResult, MethodResult

VANILLA_ALPHA = 0.35
PREFERRED_REGRESSORS = ("linear_regression", "gaussian_process", "neural_net")
THRESHOLD_PARAM = re.compile(r"trunc|threshold|cutoff", re.IGNORECASE)


def png_bytes(fig: Figure, dpi: int = 120) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", metadata={"Software": None})
    return buf.getvalue()


def _colors(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


def _method_colors(methods) -> dict[str, Any]:
    """One colour per method, shared by its variants (vanilla is drawn transparent)."""
    names: list[str] = []
    for m in methods:
        if m not in names:
            names.append(m)
    return dict(zip(names, _colors(len(names))))


def _label(method: str, variant: str | None) -> str:
    return method if variant is None else f"{method} ({variant.replace('_', '-')})"


def _yerr(row: Mapping[str, Any]) -> tuple[float, float]:
    loss = row["loss_over_min_pct"]
    ci = loss.get("ci95")
    if not ci:
        return (0.0, 0.0)
    return (max(0.0, loss["mean"] - ci[0]), max(0.0, ci[1] - loss["mean"]))


# --------------------------------------------------------------------------------------------
# Fig. 9 left
# --------------------------------------------------------------------------------------------
def fig9_left(panels: Sequence[tuple[str, Sequence[Mapping[str, Any]]]]) -> Figure | None:
    """Bars of mean loss over min per method, one panel per experiment (leaderboard rows)."""
    panels = [(name, [r for r in rows if r["loss_over_min_pct"]["mean"] is not None]) for name, rows in panels]
    panels = [(name, rows) for name, rows in panels if rows]
    if not panels:
        return None
    fig = Figure(figsize=(max(6.0, 0.9 * max(len(r) for _, r in panels)), 4.2 * len(panels)))
    for i, (name, rows) in enumerate(panels):
        ax = fig.add_subplot(len(panels), 1, i + 1)
        methods: list[str] = []
        for r in rows:
            if r["method"] not in methods:
                methods.append(r["method"])
        # learners (with variants) first, in order of their best row; baselines after
        learners = [m for m in methods if any(r["method"] == m and r["variant"] for r in rows)]
        methods = learners + [m for m in methods if m not in learners]
        colors = _method_colors(methods)
        ticks, labels = [], []
        x = 0.0
        for m in methods:
            by_variant = {r["variant"]: r for r in rows if r["method"] == m}
            order = [v for v in ("vanilla", "data_efficient") if v in by_variant]
            order += [v for v in by_variant if v not in order]
            width = 0.8 / len(order)
            for j, v in enumerate(order):
                r = by_variant[v]
                is_baseline = v is None
                ax.bar(x + (j - (len(order) - 1) / 2) * width, r["loss_over_min_pct"]["mean"], width * 0.95,
                       color="0.45" if is_baseline else colors[m],
                       alpha=VANILLA_ALPHA if v == "vanilla" else 1.0,
                       yerr=np.array(_yerr(r)).reshape(2, 1), capsize=3, ecolor="0.2",
                       label=None)
            ticks.append(x)
            labels.append(m)
            x += 1.0
        ax.set_xticks(ticks, labels, rotation=30, ha="right")
        ax.axhline(0.0, color="0.3", linewidth=0.8)
        ax.set_ylabel("loss over min cost (%)")
        ax.set_title(f"{name}: solid = data-efficient, transparent = vanilla, grey = baseline")
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 9 right
# --------------------------------------------------------------------------------------------
def fig9_right(panels: Sequence[tuple[str, pd.DataFrame]]) -> Figure | None:
    """Chosen-goal cost and true minimum cost against the number of goals offered."""
    panels = [(n, c) for n, c in panels if c is not None and len(c)]
    if not panels:
        return None
    fig = Figure(figsize=(7.5, 4.2 * len(panels)))
    for i, (name, curve) in enumerate(panels):
        ax = fig.add_subplot(len(panels), 1, i + 1)
        groups = list(curve.groupby(["method", "variant"], sort=False, dropna=False))
        colors = _method_colors(m for (m, _), _ in groups)
        for (method, variant), g in groups:
            g = g.sort_values("n_goals")
            variant = None if variant is None or (isinstance(variant, float) and math.isnan(variant)) else variant
            color = colors[method]
            ax.plot(g["n_goals"], g["predicted_min_cost"], marker="o", color=color,
                    alpha=VANILLA_ALPHA if variant == "vanilla" else 1.0, label=_label(method, variant))
        true = curve.groupby("n_goals")["true_min_cost"].mean().sort_index()
        ax.plot(true.index, true.to_numpy(), "k--", marker="s", linewidth=2, label="true minimum")
        ax.set_xlabel("number of goals considered")
        ax.set_ylabel("mean final cost")
        ax.set_title(f"{name}: cost of the predicted best goal vs the true minimum")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 8
# --------------------------------------------------------------------------------------------
def fig8_similarity(points: Sequence[tuple[float, str, Sequence[Mapping[str, Any]]]]) -> Figure | None:
    """Loss over min against train–test difference: one line per learner, random dashed.

    ``points``: ``(similarity, experiment name, leaderboard rows)`` per experiment that sets it.
    """
    series: dict[tuple[str, str | None], list[tuple[float, Mapping[str, Any]]]] = {}
    for sim, _, rows in sorted(points, key=lambda p: p[0]):
        for r in rows:
            if r["loss_over_min_pct"]["mean"] is None or not (r["variant"] or r["method"] == "random"):
                continue
            series.setdefault((r["method"], r["variant"]), []).append((float(sim), r))
    if not series:
        return None
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    colors = _method_colors(m for m, _ in series if m != "random")
    sims = sorted({p[0] for pts in series.values() for p in pts})
    nudge = 0.006 * ((sims[-1] - sims[0]) or 1.0)  # side by side, so the intervals stay readable
    for i, ((method, variant), pts) in enumerate(series.items()):
        color = colors.get(method, "k")
        xs = [p[0] + (i - (len(series) - 1) / 2) * nudge for p in pts]
        ys = [p[1]["loss_over_min_pct"]["mean"] for p in pts]
        err = np.array([_yerr(p[1]) for p in pts]).T
        style = dict(color="k", linestyle="--", marker="s") if method == "random" else \
            dict(color=color, marker="o", alpha=VANILLA_ALPHA if variant == "vanilla" else 1.0)
        ax.errorbar(xs, ys, yerr=err, capsize=3, label=_label(method, variant), **style)
    ax.set_xlabel("train–test difference (suite `similarity`)")
    ax.set_ylabel("loss over min cost (%)")
    ax.set_title("generalisation against train–test similarity")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 4
# --------------------------------------------------------------------------------------------
def fig4_polar(runs: pd.DataFrame | None, situation_id: str) -> Figure | None:
    """Final cost against the goal's yaw for one situation (straight-line runs that succeeded)."""
    if runs is None or not len(runs) or not {"situation_id", "yaw", "cost", "status"} <= set(runs.columns):
        return None
    sel = runs[runs["situation_id"].astype(str) == situation_id]
    if "init" in sel.columns:
        sel = sel[sel["init"].astype(str) == "straight_line"]
    ok = ~sel["status"].astype(str).isin(list(FAILED_STATUSES)) & np.isfinite(sel["cost"].to_numpy(dtype=float))
    sel = sel[ok].sort_values("yaw")
    if len(sel) < 2:
        return None
    yaw = sel["yaw"].to_numpy(dtype=float)
    cost = sel["cost"].to_numpy(dtype=float)
    best, worst = int(np.argmin(cost)), int(np.argmax(cost))
    fig = Figure(figsize=(9.0, 4.5))
    ax = fig.add_subplot(1, 2, 1, projection="polar")
    ax.plot(np.append(yaw, yaw[0]), np.append(cost, cost[0]), color="k", linewidth=1.5)
    ax.plot(yaw, cost, "k.", markersize=4)
    ax.plot([yaw[best]], [cost[best]], marker="*", color="green", markersize=16, linestyle="none",
            label=f"best goal (yaw {np.degrees(yaw[best]):.0f}°)")
    ax.plot([yaw[worst]], [cost[worst]], marker="o", color="red", markersize=10, linestyle="none",
            label=f"worst goal (yaw {np.degrees(yaw[worst]):.0f}°)")
    ax.set_title(f"{situation_id}: final cost vs goal yaw", pad=14)
    ax.legend(fontsize="small", loc="lower left", bbox_to_anchor=(-0.1, -0.2))
    bar = fig.add_subplot(1, 2, 2)
    bar.bar(["best", "worst"], [cost[best], cost[worst]], color=["green", "red"])
    bar.set_ylabel("final cost")
    bar.set_title(f"worst / best = {cost[worst] / cost[best]:.2f}" if cost[best] > 0 else "best vs worst")
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# Fig. 6
# --------------------------------------------------------------------------------------------
def _criterion_value(entry: Mapping[str, Any]) -> Any:
    """What the search ranked a combination by (older curves: the validation loss)."""
    return entry.get("criterion_value", entry.get("loss_over_min_pct"))


CRITERION_LABELS = {"loss_over_min": "validation loss over min (%)",
                    "low_cost_fit_error": "fit error, low/medium-cost validation rows (RMSE)"}


def _criterion_label(result: MethodResult) -> str:
    names = {e.get("criterion", "loss_over_min") for e in result.validation_curve}
    return CRITERION_LABELS.get(names.pop(), "validation criterion") if len(names) == 1 else "validation criterion"


def _threshold_curve(result: MethodResult) -> tuple[str, np.ndarray, np.ndarray] | None:
    """(param, thresholds, best validation criterion at each) from a validation curve, else None."""
    names = {k for e in result.validation_curve for k in e["params"] if THRESHOLD_PARAM.search(k)}
    if not names:
        return None
    name = sorted(names)[0]
    best: dict[float, float] = {}
    for e in result.validation_curve:
        t, loss = e["params"].get(name), _criterion_value(e)
        if isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t) and loss is not None \
                and math.isfinite(loss):
            best[float(t)] = min(best.get(float(t), math.inf), float(loss))  # min over the other params
    if len(best) < 2:
        return None
    ts = np.array(sorted(best))
    return name, ts, np.array([best[t] for t in ts])


def _pick_regressor(methods: Sequence[MethodResult]) -> str | None:
    names = [m.method for m in methods if m.predictions is not None and len(m.predictions)]
    names += [m.method for m in methods if m.variant == "data_efficient" and _threshold_curve(m)]
    for preferred in PREFERRED_REGRESSORS:
        if preferred in names:
            return preferred
    return names[0] if names else None


def fig6_truncation(result: ExperimentResult) -> Figure | None:
    """Actual vs predicted cost (vanilla, truncated) and validation loss against the threshold."""
    method = _pick_regressor(result.methods)
    if method is None:
        return None
    by_variant = {m.variant: m for m in result.methods if m.method == method}
    panels: list[tuple[str, Any]] = []
    for variant, title in (("vanilla", "without truncation"), ("data_efficient", "with truncation")):
        m = by_variant.get(variant)
        if m is not None and m.predictions is not None and len(m.predictions):
            panels.append(("scatter", (f"{method} {title}", m)))
    de = by_variant.get("data_efficient")
    curve = _threshold_curve(de) if de is not None else None
    if curve is not None:
        panels.append(("curve", (f"{method}: validation criterion vs {curve[0]}", curve)))
    if not panels:
        return None
    fig = Figure(figsize=(4.2 * len(panels), 4.0))
    for i, (kind, (title, data)) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        if kind == "scatter":
            p = data.predictions
            actual, predicted = p["cost"].to_numpy(dtype=float), p["predicted_cost"].to_numpy(dtype=float)
            keep = np.isfinite(actual) & np.isfinite(predicted)
            ax.scatter(actual[keep], predicted[keep], s=8, alpha=0.6)
            lo = float(min(actual[keep].min(), predicted[keep].min())) if keep.any() else 0.0
            hi = float(max(actual[keep].max(), predicted[keep].max())) if keep.any() else 1.0
            ax.plot([lo, hi], [lo, hi], "k--", linewidth=0.8)
            ax.set_xlabel("actual final cost")
            ax.set_ylabel("predicted cost")
            hp = ", ".join(f"{k}={v}" for k, v in data.hyperparameters.items() if THRESHOLD_PARAM.search(k))
            ax.set_title(title + (f"\n{hp}" if hp else ""), fontsize="medium")
        else:
            name, ts, losses = data
            ax.plot(ts, losses, marker="o")
            ax.axvline(ts[int(np.argmin(losses))], color="green", linestyle=":", label="chosen")
            ax.set_xlabel(f"truncation threshold: {name}")
            ax.set_ylabel(_criterion_label(de))
            ax.set_title(title, fontsize="medium")
            ax.legend(fontsize="small")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# Paired win rates and validation searches (issue 15)
# --------------------------------------------------------------------------------------------
def paired_win_rates(name: str, rows: Sequence[Mapping[str, Any]]) -> Figure | None:
    """Method × method share of shared test situations the row's method wins; ``*``: Holm-significant."""
    from harness.stats import win_rates

    losses = {_label(r["method"], r["variant"]): r.get("per_situation") or {} for r in rows}
    labels, W, S = win_rates(losses)
    if len(labels) < 2:
        return None
    size = max(4.0, 0.45 * len(labels) + 2.0)
    fig = Figure(figsize=(size + 1.0, size))
    ax = fig.add_subplot(1, 1, 1)
    image = ax.imshow(np.ma.masked_invalid(W), vmin=0.0, vmax=1.0, cmap="RdYlGn")
    for i in range(len(labels)):
        for j in range(len(labels)):
            if i != j and np.isfinite(W[i, j]):
                ax.text(j, i, f"{W[i, j]:.2f}" + ("*" if S[i, j] else ""), ha="center", va="center",
                        fontsize="x-small")
    ax.set_xticks(range(len(labels)), labels, rotation=90, fontsize="small")
    ax.set_yticks(range(len(labels)), labels, fontsize="small")
    ax.set_xlabel("against (column)")
    ax.set_title(f"{name}: paired win rate of the row's method (* Holm-significant, Wilcoxon)", fontsize="medium")
    fig.colorbar(image, ax=ax, fraction=0.046, pad=0.04, label="share of shared situations won")
    fig.tight_layout()
    return fig


def validation_searches(result: ExperimentResult) -> Figure | None:
    """One panel per method with a searched grid: criterion per combination, the chosen one marked."""
    searched = [m for m in result.methods if len(m.validation_curve) >= 2]
    if not searched:
        return None
    cols = min(3, len(searched))
    rows = math.ceil(len(searched) / cols)
    fig = Figure(figsize=(4.6 * cols, 3.6 * rows))
    for k, m in enumerate(searched):
        ax = fig.add_subplot(rows, cols, k + 1)
        values = np.array([np.nan if v is None else float(v) for v in map(_criterion_value, m.validation_curve)])
        names = list(m.validation_curve[0]["params"])
        numeric = len(names) == 1 and all(isinstance(e["params"][names[0]], (int, float)) for e in m.validation_curve)
        x = np.array([float(e["params"][names[0]]) for e in m.validation_curve]) if numeric \
            else np.arange(len(values), dtype=float)
        ax.plot(x, values, marker="o", markersize=3)
        chosen = [i for i, e in enumerate(m.validation_curve)
                  if all(m.hyperparameters.get(n) == e["params"][n] for n in names)]
        if chosen:
            ax.plot(x[chosen[0]], values[chosen[0]], marker="*", markersize=14, color="green", linestyle="none",
                    label="chosen")
            ax.legend(fontsize="x-small")
        if numeric:
            ax.set_xlabel(names[0])
            if x.min() > 0 and x.max() / x.min() > 50:
                ax.set_xscale("log")
        else:
            ax.set_xlabel("combination of " + " × ".join(names) + " (grid order)", fontsize="small")
        ax.set_ylabel(_criterion_label(m), fontsize="small")
        ax.set_title(_label(m.method, m.variant), fontsize="medium")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{result.name}: validation search per method", fontsize="medium")
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
# All of them
# --------------------------------------------------------------------------------------------
# the paper's figures, which write_outputs may have drawn in the render process while it draws the
# per-experiment ones (harness/report/write.py)
PAPER_FIGURES = ("fig9_left.png", "fig9_right.png", "fig8_similarity.png", "fig4_polar.png", "fig6_truncation.png")


def figure_names(experiments: Sequence[ExperimentResult]) -> list[str]:
    """The file names :func:`render_figures` may draw, in its order (the paper's first); a figure
    whose data does not exist is among them and comes out of it undrawn."""
    return [*PAPER_FIGURES, *(f"{kind}_{e.name}.png" for e in experiments for kind in ("paired", "validation"))]


def figure_runs(runs: pd.DataFrame | None) -> pd.DataFrame | None:
    """The runs the figures read: replication 0's (situation ids repeat across replications)."""
    if runs is not None and "replication" in runs.columns:
        return runs[runs["replication"] == 0]
    return runs


def render_figure(name: str, experiments: Sequence[ExperimentResult], board: Mapping[str, Any],
                  runs: pd.DataFrame | None, polar_situation: str | None) -> bytes | None:
    """The figure ``name`` of :func:`render_figures`, ``None`` when its data does not exist."""
    return render_figures(experiments, board, runs, polar_situation, only=(name,)).get(name)


def render_figures(experiments: Sequence[ExperimentResult], board: Mapping[str, Any],
                   runs: pd.DataFrame | None, polar_situation: str | None,
                   only: Sequence[str] | None = None) -> dict[str, bytes]:
    """Every figure whose data exists, as ``{file name: PNG bytes}`` (those named in ``only``, if
    given)."""
    runs = figure_runs(runs)
    rows = {e["name"]: e["rows"] for e in board["experiments"]}
    main = [(e.name, rows[e.name]) for e in experiments if e.similarity is None]
    similar = [(float(e.similarity), e.name, rows[e.name]) for e in experiments if e.similarity is not None]
    drawers: dict[str, Any] = {  # each drawn only if asked for
        "fig9_left.png": lambda: fig9_left(main),
        "fig9_right.png": lambda: fig9_right([(e.name, e.goal_count_curve) for e in experiments]),
        "fig8_similarity.png": lambda: fig8_similarity(similar),
        "fig4_polar.png": lambda: fig4_polar(runs, polar_situation) if polar_situation else None,
        "fig6_truncation.png": lambda: next((f for f in (fig6_truncation(e) for e in experiments) if f is not None),
                                            None),
    }
    for e in experiments:
        drawers[f"paired_{e.name}.png"] = lambda e=e: paired_win_rates(e.name, rows[e.name])
        drawers[f"validation_{e.name}.png"] = lambda e=e: validation_searches(e)
    out = {}
    for name, draw in drawers.items():
        if only is None or name in only:
            fig = draw()
            if fig is not None:
                out[name] = png_bytes(fig)
    return out

