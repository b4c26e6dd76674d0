"""``harness compare BASE.json NEW.json``: regression tracking between two leaderboards (docs/design.md §6).

Rows are matched on (experiment, method, variant). Each metric has a direction and a tolerance;
a metric that moved the wrong way by more than its tolerance is a regression, and so is a row
(or a metric value) that vanished. Rows that appeared are listed but never fail.

Default tolerances (override with ``--tolerance METRIC=VALUE``; ``VALUE`` is absolute, in the
metric's unit, or relative to the base value with a ``%`` suffix, e.g. ``loss_mean=10%``):

==================== ========= ====================================
metric               better    default tolerance
==================== ========= ====================================
loss_mean            lower     +2.0 percentage points (absolute)
loss_median          lower     +2.0 percentage points (absolute)
best_goal_rate       higher    −0.05 (absolute)
collision_free_rate  higher    −0.05 (absolute)
==================== ========= ====================================

Exit codes: 0 nothing regressed, 1 a regression, 2 unreadable or non-leaderboard input.

``--paired`` (issue 15 item 5) compares the loss metrics per situation where both leaderboards
carry ``per_situation`` losses: "the same situations" are those whose content key (the first 16 hex
digits of ``Situation.key()``: geometry, robot and start — not the split, index or replication)
appears in both rows, so two runs with different replication counts, or different split seeds
that happen to share situations, pair exactly on what they share. For such a row ``loss_mean``'s
change is the mean paired difference (new − base) and ``loss_median``'s the difference of the
medians over the shared situations; either is a regression only when it is beyond tolerance **and**
the two-sided Wilcoxon signed-rank test of the paired differences is significant (p < ``--alpha``,
default 0.05). The rates cannot be paired from losses: they are compared as without ``--paired``
when both rows cover the same situations, and left out (with a note) when they do not. A row
without per-situation data on either side, or without a shared situation, is compared as without
``--paired`` (noted). Without ``--paired`` nothing changes.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import click

from harness.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_REGRESSION, BadInputError


@dataclass(frozen=True)
class Metric:
    name: str
    path: tuple[str, ...]
    lower_is_better: bool
    label: str


METRICS: dict[str, Metric] = {
    m.name: m
    for m in (
        Metric("loss_mean", ("loss_over_min_pct", "mean"), True, "loss over min, mean (%)"),
        Metric("loss_median", ("loss_over_min_pct", "median"), True, "loss over min, median (%)"),
        Metric("best_goal_rate", ("best_goal_rate",), False, "best-goal rate"),
        Metric("collision_free_rate", ("collision_free_rate",), False, "collision-free rate"),
    )
}
ALIASES = {".".join(m.path): m.name for m in METRICS.values()}


@dataclass(frozen=True)
class Tolerance:
    """Allowed movement in the worse direction: ``value`` absolute, or a fraction of |base|."""

    value: float
    relative: bool = False

    def allowed(self, base: float) -> float:
        return self.value * abs(base) if self.relative else self.value

    def __str__(self) -> str:
        return f"{100 * self.value:g}%" if self.relative else f"{self.value:g}"


DEFAULT_TOLERANCES: dict[str, Tolerance] = {
    "loss_mean": Tolerance(2.0),
    "loss_median": Tolerance(2.0),
    "best_goal_rate": Tolerance(0.05),
    "collision_free_rate": Tolerance(0.05),
}


def parse_tolerance(text: str) -> tuple[str, Tolerance]:
    """``METRIC=ABS`` or ``METRIC=REL%`` (e.g. ``loss_mean=1.5``, ``best_goal_rate=10%``)."""
    if "=" not in text:
        raise ValueError(f"tolerance {text!r} is not METRIC=VALUE (e.g. loss_mean=2 or loss_mean=10%)")
    name, value = (part.strip() for part in text.split("=", 1))
    name = ALIASES.get(name, name)
    if name not in METRICS:
        raise ValueError(f"unknown metric {name!r} in tolerance {text!r}; metrics: {', '.join(METRICS)}")
    relative = value.endswith("%")
    try:
        number = float(value[:-1] if relative else value)
    except ValueError:
        raise ValueError(f"tolerance {text!r}: {value!r} is not a number (or a number followed by %)") from None
    if not math.isfinite(number) or number < 0:
        raise ValueError(f"tolerance {text!r} must be a finite, non-negative number")
    return name, Tolerance(number / 100.0 if relative else number, relative)


# --------------------------------------------------------------------------------------------
# Comparison
# --------------------------------------------------------------------------------------------
RowKey = tuple[str, str, str | None]


def _label(key: RowKey) -> str:
    exp, method, variant = key
    return f"{exp}: {method}" + (f" ({variant})" if variant else "")


@dataclass
class MetricChange:
    experiment: str
    method: str
    variant: str | None
    metric: str
    base: float | None
    new: float | None
    delta: float | None
    tolerance: str
    verdict: str  # "worse" (beyond tolerance), "better" (beyond tolerance), "within", "vanished", "appeared"
    p: float | None = None  # --paired: Wilcoxon p of the per-situation differences
    n_paired: int | None = None  # --paired: situations both rows scored

    @property
    def row(self) -> str:
        return _label((self.experiment, self.method, self.variant))


@dataclass
class CompareReport:
    changes: list[MetricChange] = field(default_factory=list)
    appeared: list[RowKey] = field(default_factory=list)
    vanished: list[RowKey] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def worse(self) -> list[MetricChange]:
        return [c for c in self.changes if c.verdict in ("worse", "vanished")]

    @property
    def better(self) -> list[MetricChange]:
        return [c for c in self.changes if c.verdict in ("better", "appeared")]

    @property
    def regressed(self) -> bool:
        return bool(self.worse or self.vanished)

    @property
    def exit_code(self) -> int:
        return EXIT_REGRESSION if self.regressed else EXIT_OK

    def to_dict(self) -> dict[str, Any]:
        return {
            "regressed": self.regressed,
            "worse": [asdict(c) for c in self.worse],
            "better": [asdict(c) for c in self.better],
            "within_tolerance": [asdict(c) for c in self.changes if c.verdict == "within"],
            "appeared": [dict(zip(("experiment", "method", "variant"), k)) for k in self.appeared],
            "vanished": [dict(zip(("experiment", "method", "variant"), k)) for k in self.vanished],
            "notes": list(self.notes),
        }

    def _lines(self, bullet: str, code: str) -> list[str]:
        def fmt(v):
            return "–" if v is None else f"{v:.4g}"

        def change(c: MetricChange) -> str:
            paired = "" if c.p is None else f", paired over {c.n_paired} situations, Wilcoxon p {c.p:.3g}"
            delta = "" if c.delta is None else f" ({c.delta:+.4g}, tolerance {c.tolerance}{paired})"
            return f"{bullet}{code}{c.row}{code} {METRICS[c.metric].label}: {fmt(c.base)} -> {fmt(c.new)}{delta}"

        out = []
        sections = (
            ("Worse (regressions)", [change(c) for c in self.worse]),
            ("Better", [change(c) for c in self.better]),
            ("Vanished rows (regressions)", [f"{bullet}{code}{_label(k)}{code}" for k in self.vanished]),
            ("Appeared rows", [f"{bullet}{code}{_label(k)}{code}" for k in self.appeared]),
            ("Notes", [f"{bullet}{n}" for n in self.notes]),
        )
        for title, items in sections:
            if items:
                out += [title + ":", *items, ""]
        return out

    def to_text(self) -> str:
        verdict = "REGRESSION" if self.regressed else "ok: nothing regressed beyond tolerance"
        n_within = sum(c.verdict == "within" for c in self.changes)
        return "\n".join([*self._lines("  ", ""), f"{verdict} ({n_within} metric values within tolerance)"])

    def to_markdown(self) -> str:
        verdict = "**Regression**" if self.regressed else "**OK**: nothing regressed beyond tolerance"
        return "\n".join(["## Leaderboard comparison", "", verdict, "", *self._lines("- ", "`")]).rstrip() + "\n"


def _rows(board: Mapping[str, Any], which: str) -> dict[RowKey, Mapping[str, Any]]:
    rows: dict[RowKey, Mapping[str, Any]] = {}
    for exp in board["experiments"]:
        for row in exp["rows"]:
            key = (exp["name"], row["method"], row["variant"])
            if key in rows:
                raise ValueError(f"{which} leaderboard lists {_label(key)} twice")
            rows[key] = row
    return rows


def _value(row: Mapping[str, Any], metric: Metric) -> float | None:
    v: Any = row
    for part in metric.path:
        if not isinstance(v, Mapping):
            return None
        v = v.get(part)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _verdict(worse_by: float, allowed: float, significant: bool = True) -> str:
    if worse_by > allowed and significant:
        return "worse"
    if -worse_by > allowed and significant:
        return "better"
    return "within"


def _paired_changes(key: RowKey, b: Mapping[str, Any], n: Mapping[str, Any], tol: Mapping[str, Tolerance],
                    alpha: float, report: CompareReport) -> list[MetricChange] | None:
    """The loss metrics of a matched row compared per situation; None when it cannot be paired."""
    import numpy as np

    from harness.stats import shared, wilcoxon_p

    bs, ns = b.get("per_situation"), n.get("per_situation")
    if not isinstance(bs, Mapping) or not isinstance(ns, Mapping):
        report.notes.append(f"{_label(key)}: no per-situation losses on both sides; compared unpaired")
        return None
    keys = shared(ns, bs)
    if not keys:
        report.notes.append(f"{_label(key)}: no shared situation; compared unpaired")
        return None
    new_l = np.array([float(ns[k]) for k in keys])
    base_l = np.array([float(bs[k]) for k in keys])
    p = wilcoxon_p(new_l - base_l)
    significant = p is not None and p < alpha
    out = []
    for name, delta, bv in (("loss_mean", float(np.mean(new_l - base_l)), float(np.mean(base_l))),
                            ("loss_median", float(np.median(new_l) - np.median(base_l)), float(np.median(base_l)))):
        t = tol[name]
        verdict = _verdict(delta, t.allowed(bv) + 1e-12, significant)
        out.append(MetricChange(key[0], key[1], key[2], name, bv, bv + delta, delta, str(t), verdict, p, len(keys)))
    if set(bs) != set(ns):
        report.notes.append(f"{_label(key)}: paired over {len(keys)} shared situations (base {len(bs)}, new "
                            f"{len(ns)}); rates not compared (different situations)")
    return out


def compare_leaderboards(base: Mapping[str, Any], new: Mapping[str, Any],
                         tolerances: Mapping[str, Tolerance] | None = None, paired: bool = False,
                         alpha: float = 0.05) -> CompareReport:
    """Compare two schema-1 leaderboards metric by metric (direction- and tolerance-aware);
    ``paired``: the loss metrics per shared situation, significance required (module docstring)."""
    tol = {**DEFAULT_TOLERANCES, **dict(tolerances or {})}
    report = CompareReport()
    if base.get("suite") != new.get("suite"):
        report.notes.append(f"different suites: {base.get('suite')!r} vs {new.get('suite')!r}")
    base_rows, new_rows = _rows(base, "base"), _rows(new, "new")
    report.vanished = [k for k in base_rows if k not in new_rows]
    report.appeared = [k for k in new_rows if k not in base_rows]
    for key, b in base_rows.items():
        n = new_rows.get(key)
        if n is None:
            continue
        if b.get("n_test_situations") != n.get("n_test_situations"):
            report.notes.append(f"{_label(key)}: scored on {b.get('n_test_situations')} test situations, "
                                f"now {n.get('n_test_situations')}")
        done: set[str] = set()
        if paired:
            changes = _paired_changes(key, b, n, tol, alpha, report)
            if changes is not None:
                report.changes += changes
                done = {"loss_mean", "loss_median"}
                if set(b["per_situation"]) != set(n["per_situation"]):
                    done |= {"best_goal_rate", "collision_free_rate"}
        for metric in METRICS.values():
            if metric.name in done:
                continue
            bv, nv = _value(b, metric), _value(n, metric)
            t = tol[metric.name]
            if bv is None and nv is None:
                continue
            if nv is None:
                verdict, delta = "vanished", None
            elif bv is None:
                verdict, delta = "appeared", None
            else:
                delta = nv - bv
                worse_by = delta if metric.lower_is_better else -delta
                allowed = t.allowed(bv) + 1e-12  # leaderboards are rounded to 1e-6
                verdict = _verdict(worse_by, allowed)
            report.changes.append(MetricChange(key[0], key[1], key[2], metric.name, bv, nv, delta, str(t), verdict))
    return report


# --------------------------------------------------------------------------------------------
# Command
# --------------------------------------------------------------------------------------------
# An input file is unreadable or not a leaderboard: the harness's own bad-input error (exit 2).
InputError = BadInputError


def load_leaderboard(path: str | Path) -> dict:
    """Read and validate a leaderboard; :class:`InputError` with a readable message otherwise."""
    from jsonschema import ValidationError

    from harness.report.leaderboard import validate_leaderboard

    try:
        text = Path(path).read_text("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        board = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}:{exc.lineno}:{exc.colno}: not JSON: {exc.msg}") from None
    if isinstance(board, dict) and "schema" in board and board["schema"] != 1:
        raise InputError(f"{path}: leaderboard schema {board['schema']!r} is not supported (this harness reads 1)")
    try:
        validate_leaderboard(board)
    except ValidationError as exc:
        where = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise InputError(f"{path}: not a leaderboard (schema 1): at {where}: {exc.message}") from None
    return board


class _ToleranceType(click.ParamType):
    name = "METRIC=VALUE"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        try:
            return parse_tolerance(value)
        except ValueError as exc:
            self.fail(str(exc), param, ctx)


@click.command("compare")
@click.argument("base", type=click.Path(dir_okay=False))
@click.argument("new", type=click.Path(dir_okay=False))
@click.option("--tolerance", "tolerances", multiple=True, type=_ToleranceType(),
              help="Allowed worsening of a metric: METRIC=ABS or METRIC=REL% (repeatable). Metrics: "
                   "loss_mean, loss_median (default 2 percentage points), best_goal_rate, "
                   "collision_free_rate (default 0.05).")
@click.option("--format", "fmt", type=click.Choice(["text", "md", "json"]), default="text", show_default=True)
@click.option("--paired", is_flag=True,
              help="Compare the loss metrics per shared situation (rows' per_situation, matched by situation "
                   "content key): a regression must be beyond tolerance and significant (Wilcoxon).")
@click.option("--alpha", type=click.FloatRange(0.0, 1.0, min_open=True), default=0.05, show_default=True,
              help="Significance level of --paired.")
@click.pass_context
def compare_command(ctx, base, new, tolerances, fmt, paired, alpha):
    """Compare leaderboard NEW.json against BASE.json; exit 1 if anything regressed.

    Lower loss over min is better; higher best-goal and collision-free rates are better. A row
    that vanished is a regression; one that appeared is not. With --paired the loss metrics are
    compared on the situations both leaderboards scored and must also be significantly worse.
    Exit 2 on unreadable input.
    """
    try:
        base_board, new_board = load_leaderboard(base), load_leaderboard(new)
        report = compare_leaderboards(base_board, new_board, dict(tolerances), paired=paired, alpha=alpha)
    except (InputError, ValueError) as exc:
        click.echo(f"error: {exc}", err=True)
        ctx.exit(EXIT_BAD_INPUT)
    if fmt == "json":
        click.echo(json.dumps(report.to_dict(), indent=2))
    elif fmt == "md":
        click.echo(report.to_markdown(), nl=False)
    else:
        click.echo(report.to_text())
    ctx.exit(report.exit_code)
