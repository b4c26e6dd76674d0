"""``harness history DIR... | LEADERBOARD.json...``: a project's leaderboards over time (issue 18 item 3).

Each input is a run directory (its ``leaderboard.json``) or a leaderboard file. The runs are
ordered by their recorded time (``created``, the default), by their git commit (``--order
commit``: position of ``git`` in the history of the repository the command runs in; runs of one
commit by time) or as given. For every experiment and method (and variant) the command
tabulates each metric of :data:`harness.report.compare.METRICS` across the runs and plots it,
and marks a run where that method *got worse* than in the run before it.

"Got worse" is :func:`harness.report.compare.compare_leaderboards` with ``paired=True`` between
consecutive runs: where both rows carry per-situation losses (``per_situation``, keyed by the
situation's content key), a loss metric regressed only when it moved beyond its tolerance **and**
the two-sided Wilcoxon signed-rank test of the paired per-situation differences is significant
(``--alpha``); rows without per-situation data are compared on their summary values and tolerance
alone (said in the notes). A row that vanished counts as worse. With few test situations the
Wilcoxon test cannot be significant at all (n = 4: the smallest two-sided p is 0.125).

Writes ``history.md`` and ``history.png`` into ``--out``. Exit 0, or 1 with ``--fail-on-regression``
when the newest run got worse than the one before it; 2 for unreadable input.
"""

from __future__ import annotations

import io
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import click

from harness.errors import EXIT_OK, EXIT_REGRESSION, BadInputError
from harness.report.compare import (DEFAULT_TOLERANCES, METRICS, MetricChange, Tolerance, compare_leaderboards,
                                    load_leaderboard, parse_tolerance)

RowKey = tuple[str, str, Any]  # (experiment, method, variant)
ORDERS = ("time", "commit", "given")


@dataclass
class Entry:
    """One run of the history: where it came from and its leaderboard."""

    path: Path
    board: dict

    @property
    def created(self) -> str:
        return str(self.board.get("created") or "")

    @property
    def commit(self) -> str:
        return str(self.board.get("git") or "").split("-")[0]


@dataclass
class History:
    entries: list[Entry]
    rows: list[RowKey]                                           # every (experiment, method, variant) seen
    values: dict[tuple[RowKey, str], list[float | None]]         # (row, metric) -> value per entry
    worse: dict[int, list[MetricChange]] = field(default_factory=dict)  # entry index -> its regressions
    vanished: dict[int, list[RowKey]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def is_worse(self, i: int, row: RowKey, metric: str) -> MetricChange | None:
        for c in self.worse.get(i, []):
            if (c.experiment, c.method, c.variant) == row and c.metric == metric:
                return c
        return None

    @property
    def latest_regressed(self) -> bool:
        last = len(self.entries) - 1
        return bool(self.worse.get(last) or self.vanished.get(last))


def label(row: RowKey) -> str:
    _, method, variant = row
    return method + (f" ({variant})" if variant else "")


def load_entries(paths: Sequence[str | Path]) -> list[Entry]:
    """A leaderboard per input: ``DIR/leaderboard.json`` for a directory, else the file itself."""
    out = []
    for p in map(Path, paths):
        file = p / "leaderboard.json" if p.is_dir() else p
        if not file.exists():
            raise BadInputError(f"{p}: no leaderboard ({file} does not exist)")
        out.append(Entry(file, load_leaderboard(file)))
    return out


def _commit_positions(repo: Path) -> dict[str, int]:
    try:
        text = subprocess.run(["git", "rev-list", "--topo-order", "--reverse", "HEAD"], cwd=repo,
                              capture_output=True, text=True, check=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        raise BadInputError(f"--order commit needs a git repository at {repo}: {exc}") from None
    return {c: i for i, c in enumerate(text.split())}


def order_entries(entries: list[Entry], order: str, repo: str | Path = ".") -> list[Entry]:
    """``time``: by ``created``; ``commit``: by the commit's position in ``repo``'s history, then
    time; ``given``: as given."""
    if order == "given":
        return list(entries)
    if order == "time":
        return sorted(entries, key=lambda e: e.created)
    if order != "commit":
        raise BadInputError(f"unknown order {order!r}; one of {', '.join(ORDERS)}")
    positions = _commit_positions(Path(repo))

    def position(e: Entry) -> int:
        hits = [i for c, i in positions.items() if e.commit and c.startswith(e.commit)]
        if not hits:
            raise BadInputError(f"{e.path}: its commit {e.commit or '(none)'!r} is not in the history of {repo}")
        return hits[0]

    return sorted(entries, key=lambda e: (position(e), e.created))


def build_history(entries: Sequence[Entry], tolerances: Mapping[str, Tolerance] | None = None,
                  alpha: float = 0.05) -> History:
    """Every metric of every row across ``entries`` (already ordered) and the paired check between
    each run and the one before it."""
    rows: dict[RowKey, None] = {}
    for e in entries:
        for exp in e.board["experiments"]:
            for r in exp["rows"]:
                rows.setdefault((exp["name"], r["method"], r["variant"]), None)
    values: dict[tuple[RowKey, str], list[float | None]] = {}
    for row in rows:
        for metric in METRICS.values():
            values[(row, metric.name)] = [_metric(e.board, row, metric.path) for e in entries]
    history = History(list(entries), list(rows), values)
    suites = {e.board.get("suite") for e in entries}
    if len(suites) > 1:
        history.notes.append(f"the runs come from different suites: {', '.join(sorted(map(str, suites)))}")
    for i in range(1, len(entries)):
        report = compare_leaderboards(entries[i - 1].board, entries[i].board, tolerances, paired=True, alpha=alpha)
        history.worse[i] = [c for c in report.changes if c.verdict in ("worse", "vanished")]
        history.vanished[i] = list(report.vanished)
        history.notes += [f"run {i + 1} vs run {i}: {n}" for n in report.notes]
    return history


def _metric(board: Mapping, row: RowKey, path: Sequence[str]) -> float | None:
    for exp in board["experiments"]:
        if exp["name"] != row[0]:
            continue
        for r in exp["rows"]:
            if (r["method"], r["variant"]) == row[1:]:
                v: Any = r
                for part in path:
                    v = v.get(part) if isinstance(v, Mapping) else None
                return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
    return None


# ------------------------------------------------------------------------------------------------
# Outputs
# ------------------------------------------------------------------------------------------------
def history_markdown(h: History) -> str:
    lines = ["# Leaderboard history", "",
             f"{len(h.entries)} runs, oldest first. A cell marked **▲** got worse than in the run before it "
             "(paired Wilcoxon test over the shared situations where both runs carry per-situation losses, "
             "beyond the metric's tolerance; see `harness compare --paired`).", "",
             "| run | created | git | suite | leaderboard |", "|---|---|---|---|---|"]
    for i, e in enumerate(h.entries, 1):
        lines.append(f"| {i} | {e.created} | {e.board.get('git', '')} | {e.board.get('suite', '')} | `{e.path}` |")
    lines.append("")
    for exp in dict.fromkeys(r[0] for r in h.rows):
        for metric in METRICS.values():
            lines += [f"## {exp}: {metric.label}", "",
                      "| method | " + " | ".join(str(i) for i in range(1, len(h.entries) + 1)) + " |",
                      "|---|" + "---:|" * len(h.entries)]
            for row in (r for r in h.rows if r[0] == exp):
                cells = []
                for i, v in enumerate(h.values[(row, metric.name)]):
                    text = "–" if v is None else f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
                    cells.append(f"**{text} ▲**" if h.is_worse(i, row, metric.name) else text)
                lines.append(f"| {label(row)} | " + " | ".join(cells) + " |")
            lines.append("")
    regressions = [(i, c) for i in sorted(h.worse) for c in h.worse[i]]
    lines += ["## Regressions", ""]
    if not regressions:
        lines += ["None: no method got worse from one run to the next.", ""]
    for i, c in regressions:
        if c.verdict == "vanished":
            lines.append(f"- run {i + 1}: `{c.row}` {METRICS[c.metric].label} vanished")
            continue
        paired = "" if c.p is None else f", paired over {c.n_paired} situations, Wilcoxon p {c.p:.3g}"
        lines.append(f"- run {i + 1}: `{c.row}` {METRICS[c.metric].label} {c.base:.4g} -> {c.new:.4g} "
                     f"({c.delta:+.4g}, tolerance {c.tolerance}{paired})")
    for i in sorted(h.vanished):
        lines += [f"- run {i + 1}: row `{label(k)}` of {k[0]} vanished" for k in h.vanished[i]]
    if h.notes:
        lines += ["", "## Notes", "", *(f"- {n}" for n in dict.fromkeys(h.notes))]
    return "\n".join(lines).rstrip() + "\n"


def history_png(h: History) -> bytes:
    """One row of panels per experiment, one panel per metric; each method a line over the runs,
    a red triangle where it got worse."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    experiments = list(dict.fromkeys(r[0] for r in h.rows))
    metrics = list(METRICS.values())
    fig, axes = plt.subplots(len(experiments), len(metrics), figsize=(4.0 * len(metrics) + 2.6, 3.2 * len(experiments)),
                             squeeze=False)
    x = list(range(1, len(h.entries) + 1))
    colours = plt.get_cmap("tab20").colors  # 18 methods of the paper's suites: distinct colours
    for r, exp in enumerate(experiments):
        for c, metric in enumerate(metrics):
            ax = axes[r][c]
            for j, row in enumerate(k for k in h.rows if k[0] == exp):
                ys = [float("nan") if v is None else v for v in h.values[(row, metric.name)]]
                ax.plot(x, ys, marker="o", ms=3, lw=1, label=label(row), color=colours[j % len(colours)])
                bad = [(xi, y) for i, (xi, y) in enumerate(zip(x, ys)) if h.is_worse(i, row, metric.name)]
                if bad:
                    ax.plot(*zip(*bad), ls="none", marker="^", ms=9, color="red", zorder=5)
            ax.set_title(f"{exp}: {metric.label}", fontsize=9)
            ax.set_xticks(x)
            ax.set_xlabel("run (oldest first)", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    right = 1 - 2.6 / fig.get_figwidth()
    if handles:
        fig.legend(handles, labels, loc="center left", bbox_to_anchor=(right, 0.5), fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0, right, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


@click.command("history")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=".", show_default=True,
              help="Where history.md and history.png go.")
@click.option("--order", type=click.Choice(ORDERS), default="time", show_default=True,
              help="time: recorded creation time; commit: git history of --repo; given: as listed.")
@click.option("--repo", type=click.Path(file_okay=False, exists=True), default=".", show_default=True,
              help="Git repository whose history orders the runs (--order commit).")
@click.option("--tolerance", "tolerances", multiple=True, metavar="METRIC=VALUE",
              help="As for `harness compare` (e.g. loss_mean=1.0 or loss_mean=10%).")
@click.option("--alpha", type=click.FloatRange(0, 1, min_open=True), default=0.05, show_default=True,
              help="Significance level of the paired Wilcoxon test.")
@click.option("--fail-on-regression", is_flag=True, help="Exit 1 if the newest run got worse than the one before.")
def history_command(inputs, out_dir, order, repo, tolerances, alpha, fail_on_regression):
    """Tabulate and plot every method's metrics across runs (DIR or LEADERBOARD.json), marking
    where a paired check says a method got worse; writes history.md and history.png."""
    import sys

    tol = {**DEFAULT_TOLERANCES}
    for text in tolerances:
        name, t = parse_tolerance(text)
        tol[name] = t
    entries = order_entries(load_entries(inputs), order, repo)
    h = build_history(entries, tol, alpha)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "history.md").write_text(history_markdown(h), "utf-8")
    (out / "history.png").write_bytes(history_png(h))
    n_worse = sum(len(v) for v in h.worse.values())
    click.echo(f"wrote {out / 'history.md'} and {out / 'history.png'}: {len(entries)} runs, "
               f"{len(h.rows)} rows, {n_worse} regressions")
    sys.exit(EXIT_REGRESSION if fail_on_regression and h.latest_regressed else EXIT_OK)
