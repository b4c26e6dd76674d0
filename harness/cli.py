"""The ``harness`` command line (click). Exit codes (defined in :mod:`harness.errors`):
0 ok, 1 regression (compare), 2 bad input or usage, 3 some runs or methods failed, 130 interrupted."""

from __future__ import annotations

import functools
import importlib
import json
import sys
import warnings

import click

from harness import __version__
from harness.errors import EXIT_FAILED, EXIT_INTERRUPTED, HarnessError

# Commands that live beside the code they drive, loaded only when used so that
# `harness --help` and `harness validate` stay fast.
LAZY_COMMANDS = {
    "inspect": ("harness.inspect", "inspect_command"),
    "compare": ("harness.report.compare", "compare_command"),
    "render": ("harness.report.render_cli", "render_command"),
    "merge": ("harness.shards", "merge_command"),
    "export": ("harness.interop.cli", "export_group"),
    "import": ("harness.interop.cli", "import_group"),
    "history": ("harness.history", "history_command"),
}


class HarnessGroup(click.Group):
    def list_commands(self, ctx):
        return sorted(set(super().list_commands(ctx)) | set(LAZY_COMMANDS))

    def get_command(self, ctx, name):
        if name in LAZY_COMMANDS:
            module, attr = LAZY_COMMANDS[name]
            return getattr(importlib.import_module(module), attr)
        return super().get_command(ctx, name)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except HarnessError as exc:
            for line in str(exc).splitlines() or [type(exc).__name__]:  # one problem per line
                click.echo(f"error: {line}", err=True)
            sys.exit(exc.exit_code)
        except KeyboardInterrupt:
            click.echo("interrupted: finished runs are committed to the cache", err=True)
            sys.exit(EXIT_INTERRUPTED)


def _plugins(strict: bool):
    from harness.plugins import get_plugin_manager

    # lazy: a plugin module is imported when a suite names what it provides (`list` imports all)
    return get_plugin_manager(strict=strict or None, lazy=True)


def strict_option(f):
    @click.option("--strict-plugins", is_flag=True, envvar="HARNESS_STRICT_PLUGINS",
                  help="A plugin that fails to import is fatal (also HARNESS_STRICT_PLUGINS=1).")
    @functools.wraps(f)
    def wrapper(*args, strict_plugins=False, **kwargs):
        return f(*args, strict_plugins=strict_plugins, **kwargs)

    return wrapper


@click.group(cls=HarnessGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="harness")
def cli():
    """Benchmark harness: which goal should a trajectory optimizer start from?"""
    # Plugin import failures are reported as one readable line each.
    warnings.formatwarning = lambda message, category, *args, **kwargs: f"warning: {message}\n"


@cli.command("validate")
@click.argument("suite", type=click.Path(dir_okay=False))
@strict_option
def validate_cmd(suite, strict_plugins):
    """Check SUITE without running anything: schema, splits, robot, plugin names, their
    parameters, learner variants and feature columns (everything `run` would refuse)."""
    from harness.suite import load_suite

    s = load_suite(suite, plugins=_plugins(strict_plugins))
    n = sum(sp.count for sp in s.splits.values())
    click.echo(f"{suite}: ok — suite {s.name!r}, {len(s.splits)} splits ({n} situations), "
               f"{len(s.experiments)} experiments")


@cli.command("schema")
def schema_cmd():
    """Print the suite format as JSON Schema."""
    from harness.suite import json_schema

    click.echo(json.dumps(json_schema(), indent=2))


@cli.command("list")
@click.option("--json", "as_json", is_flag=True, help="One JSON object: kind -> [{name, origin, status}].")
@strict_option
def list_cmd(as_json, strict_plugins):
    """List the robots, the registered optimizers, features and learners, and every plugin module."""
    described = {"robots": _robots(), **_plugins(strict_plugins).describe()}
    if as_json:
        click.echo(json.dumps(described, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    console = Console()
    for kind, rows in described.items():
        table = Table(title=kind, show_lines=False)
        columns = ("name", "origin", "status") + (("dof", "description") if kind == "robots" else ())
        for col in columns:
            table.add_column(col)
        for row in rows:
            table.add_row(*(row.get(col, "") for col in columns))
        console.print(table)
        for row in rows:
            if row.get("error"):
                console.print(f"[red]{row['name']}[/red]: {row['error'].strip().splitlines()[-1]}")


@cli.command("run")
@click.argument("suite", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Run directory (default: runs/<suite name>).")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), envvar="HARNESS_CACHE", default=None,
              help="Experience cache (default: $HARNESS_CACHE or the user cache directory).")
@click.option("--executor", type=click.Choice(["serial", "process", "dask"]), default="process", show_default=True)
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (default: all cores).")
@click.option("--scheduler", default=None, help="Dask scheduler address tcp://host:port (dask executor).")
@click.option("--fresh", is_flag=True, help="Ignore cached runs and recompute everything.")
@click.option("--shard", default=None, metavar="K/N",
              help="Compute only shard K of N of the experience into the cache and stop (CI matrices; "
                   "then `harness merge`).")
@strict_option
def run_cmd(suite, out_dir, cache_dir, executor, workers, scheduler, fresh, shard, strict_plugins):
    """Run SUITE end to end and write leaderboards, figures and a report."""
    from harness.pipeline import run_suite

    plugins = _plugins(strict_plugins)
    if shard is not None:
        from harness.shards import parse_shard

        shard = parse_shard(shard)
    result = run_suite(suite, out_dir=out_dir, cache_dir=cache_dir, executor=executor, workers=workers,
                       scheduler=scheduler, fresh=fresh, plugins=plugins, shard=shard)
    if result.shard is not None:
        s = result.shard
        click.echo(f"shard {s['shard']}: {s['runs']} runs ({s['optimizer_runs']} computed, {s['cached_runs']} "
                   f"cached), failures: {s['failures'] or 'none'}; wrote {result.out_dir}/shard.json", err=True)
        sys.exit(result.exit_code)
    _print_leaderboard(result.leaderboard)
    click.echo(f"wrote {result.out_dir}/leaderboard.md, leaderboard.json, report.html and figures/", err=True)
    if result.exit_code == EXIT_FAILED:
        for line in _failure_lines(result.leaderboard):
            click.echo(line, err=True)
    sys.exit(result.exit_code)


def _robots() -> list[dict[str, str]]:
    """The robot data files a suite's ``robot:`` may name (read as data; the model is not built)."""
    from importlib import resources

    import yaml

    from harness.suite import robot_names

    out = []
    for name in robot_names():
        path = resources.files("harness.world") / "robots" / f"{name}.yaml"
        spec = yaml.safe_load(path.read_text())
        out.append({"name": name, "origin": f"harness/world/robots/{name}.yaml", "status": "ok",
                    "description": " ".join(str(spec.get("description", "")).split()),
                    "dof": str(len(spec.get("nominal") or []))})
    return out


def _failure_lines(board: dict) -> list[str]:
    """What exit 3 means for this run: the methods that failed (by name, with why) and the count of
    failed optimizer runs; each kind only when it happened."""
    lines = []
    for exp in board.get("experiments", []):
        for row in exp.get("rows", []):
            if row.get("error"):
                label = row["method"] + (f" ({row['variant']})" if row.get("variant") else "")
                why = str(row["error"]).strip().splitlines()[-1] if str(row["error"]).strip() else "failed"
                lines.append(f"method {label} failed in experiment {exp['name']!r}: {why}; its row has no scores")
    from harness.api import RUN_ERROR_STATUSES

    failures = {k: v for k, v in ((board.get("dataset") or {}).get("failures") or {}).items()
                if k in RUN_ERROR_STATUSES}
    n_runs = sum(int(v) for v in failures.values())
    if n_runs:
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(failures.items()))
        lines.append(f"{n_runs} optimizer runs failed ({kinds}; see runs.csv, column status)")
    return [f"exit {EXIT_FAILED}: {ln}" for ln in lines] or [f"exit {EXIT_FAILED}: some runs or methods failed"]


def _print_leaderboard(board: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=None if sys.stdout.isatty() else 110)
    for exp in board.get("experiments", []):
        table = Table(title=f"{board.get('suite')} / {exp['name']}: loss over min (%)")
        for col in ("method", "variant", "mean", "median", "95 % CI", "best goal", "collision free"):
            table.add_column(col, justify="left" if col in ("method", "variant") else "right")
        fmt = lambda x: "–" if x is None else f"{x:.2f}"  # noqa: E731
        for r in exp["rows"]:
            loss = r["loss_over_min_pct"]
            ci = loss.get("ci95")
            table.add_row(r["method"], r["variant"] or "–", fmt(loss["mean"]), fmt(loss["median"]),
                          "–" if not ci else f"[{ci[0]:.1f}, {ci[1]:.1f}]", fmt(r["best_goal_rate"]),
                          fmt(r["collision_free_rate"]))
        console.print(table)


def main():  # console script entry point
    """``harness``: the command, then an exit without the interpreter's teardown.

    Once a command has returned, its files are written, closed and renamed into place and the
    store committed and closed; what is left of a normal exit is the interpreter freeing every
    module and object one by one: ~0.8 s after a run, which has loaded pandas, matplotlib and
    scipy (a twentieth of the quickstart). So the streams are flushed, the ``atexit`` handlers run
    (logging's shutdown, multiprocessing's finalizers among them), and the process leaves with
    ``os._exit`` and the command's exit code, as the worker processes do (docs/design.md §7).
    A thread still running, or an exit code that is not a number, gets the normal exit instead.
    """
    from harness.allocator import keep_freed_memory
    from harness.collector import manage

    keep_freed_memory()  # the command's own process, as its workers (harness/allocator.py)
    manage()  # its imports frozen out of the collector's scans between stages (harness/collector.py)
    try:
        cli(prog_name="harness")
        code = 0
    except SystemExit as exc:
        code = 0 if exc.code is None else exc.code
    _leave(code)


def _leave(code) -> None:
    import atexit
    import os
    import threading

    if not isinstance(code, int) or threading.active_count() > 1:
        sys.exit(code)
    atexit._run_exitfuncs()  # what a normal exit runs before the teardown (registered handlers only)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed or broken stream (a pipe whose reader left)
            if stream is sys.stdout and code == 0:
                code = 120  # what Python's own exit returns when it cannot flush stdout
    os._exit(code)


if __name__ == "__main__":
    main()
