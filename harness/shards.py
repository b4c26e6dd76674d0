"""Shards of the experience for CI matrices, and merging their caches (issue 19 item 5).

``harness run SUITE --shard K/N`` builds the suite's situations and goal sets as usual, then
computes only the optimizer runs whose run key falls in shard ``K`` of ``N``
(:func:`in_shard`: the key is a SHA-256, so the split is deterministic, independent of the
machine, the executor and the order, and about even), commits them to its cache and stops: the
methods need the whole experience. ``harness merge A B ... --into C`` then puts every shard's
runs and goal sets into one cache, and ``harness run SUITE --cache C`` computes no experience run.

A merge checks everything before it writes anything: every source artifact against the SHA-256
in its row, and every run (goal set) that two caches both hold must agree on its result (every
column but the wall time and the error text); a damaged artifact or a conflict refuses the merge
with exit 2 and a message naming the cache and the run.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import click

from harness.errors import BadInputError, HarnessError

#: Run-table columns that may differ between two computations of the same run.
_NOT_COMPARED = frozenset({"wall_s", "error", "situation_id", "split", "yaw"})
#: Where goal sets live under a cache directory (see harness/worlds.py, build_worlds).
GOALSET_DIR = "goalsets"


@dataclass(frozen=True)
class Shard:
    """Shard ``index`` (1-based) of ``count``."""

    index: int
    count: int

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"


def parse_shard(text: str) -> Shard:
    """``"K/N"`` with 1 <= K <= N (a CI matrix's job index and size)."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
    if not m:
        raise BadInputError(f"--shard {text!r}: expected K/N, e.g. 1/4")
    k, n = int(m.group(1)), int(m.group(2))
    if not 1 <= k <= n:
        raise BadInputError(f"--shard {text!r}: K must be between 1 and N")
    return Shard(k, n)


def in_shard(run_key: str, shard: Shard | None) -> bool:
    """Whether the run with this key belongs to ``shard`` (every run, without a shard)."""
    return shard is None or int(run_key[:16], 16) % shard.count == shard.index - 1


def shard_specs(specs: list, shard: Shard | None) -> list:
    return [s for s in specs if in_shard(s.key, shard)]


def write_shard_summary(out_dir: Path, suite, shard: Shard, summaries: list) -> dict:
    """``shard.json`` in the run directory: what this shard computed (no leaderboard)."""
    failures: dict[str, int] = {}
    for sm in summaries:
        for k, v in dict(sm.failures).items():
            failures[k] = failures.get(k, 0) + int(v)
    summary = {
        "suite": suite.name,
        "shard": str(shard),
        "runs": sum(sm.optimizer_runs + sm.cached_runs for sm in summaries),
        "optimizer_runs": sum(sm.optimizer_runs for sm in summaries),
        "cached_runs": sum(sm.cached_runs for sm in summaries),
        "failures": failures,
        "experience_wall_s": round(sum(sm.wall_s for sm in summaries), 2),
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "shard.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


# ---------------------------------------------------------------------------------------------
# Merging caches
# ---------------------------------------------------------------------------------------------
class MergeError(HarnessError):
    """A merge that would lose or mix up results: nothing was written."""


@dataclass
class MergeReport:
    runs_added: int = 0
    runs_present: int = 0           # already in the target, identical
    goal_sets_added: int = 0
    goal_sets_present: int = 0
    sources: list[str] = field(default_factory=list)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


def _differences(row: dict, other: dict) -> list[str]:
    return [c for c in row if c not in _NOT_COMPARED and not _same(row[c], other.get(c))]


def _open_existing(directory: Path):
    from harness.store import STORE_SCHEMA, Store

    if not (directory / f"runs-v{STORE_SCHEMA}.sqlite").is_file():
        raise MergeError(f"{directory} is not an experience cache (no runs-v{STORE_SCHEMA}.sqlite)")
    return Store.open(directory)


def _goal_sets(directory: Path) -> dict[str, tuple[Path, object]]:
    out = {}
    for path in sorted((directory / GOALSET_DIR).glob("*.json")):
        try:
            out[path.name] = (path, json.loads(path.read_text()))
        except (OSError, ValueError) as exc:
            raise MergeError(f"goal set {path} is unreadable: {exc}") from None
    return out


def merge_caches(sources: list[Path | str], into: Path | str) -> MergeReport:
    """Merge the experience caches ``sources`` into ``into`` (created if needed); see the module docs."""
    from harness.store import Store, StoreError

    target_dir = Path(into).expanduser()
    source_dirs = [Path(s).expanduser() for s in sources]
    if any(s.resolve() == target_dir.resolve() for s in source_dirs if s.exists()):
        raise MergeError(f"{target_dir} is both a source and the target")
    problems: list[str] = []
    runs: dict[str, tuple[dict, tuple, Path]] = {}  # key -> (row, (trajectory, cost history), source)
    goal_sets: dict[str, tuple[Path, object]] = {}
    report = MergeReport(sources=[str(s) for s in source_dirs])
    target_dir.mkdir(parents=True, exist_ok=True)
    target = Store.open(target_dir)
    try:
        # 1. read and verify everything; nothing is written while a problem may still turn up
        for directory in source_dirs:
            store = _open_existing(directory)
            try:
                for key in store.keys():
                    try:
                        row, traj, history = store.read(key)
                    except StoreError as exc:
                        problems.append(str(exc))
                        continue
                    seen = runs.get(key)
                    if seen is not None:
                        diff = _differences(row, seen[0])
                        if diff:
                            problems.append(f"run {key}: {directory} and {seen[2]} disagree on {', '.join(diff)}")
                        continue
                    runs[key] = (row, (traj, history), directory)
            finally:
                store.close()
            for name, (path, doc) in _goal_sets(directory).items():
                seen = goal_sets.get(name)
                if seen is not None and seen[1] != doc:
                    problems.append(f"goal set {name}: {path} and {seen[0]} differ")
                goal_sets.setdefault(name, (path, doc))
        present = set(target.keys())
        for key, (row, _, directory) in runs.items():
            if key in present:
                try:
                    mine, _, _ = target.read(key)
                except StoreError as exc:
                    problems.append(f"the target: {exc}")
                    continue
                diff = _differences(row, mine)
                if diff:
                    problems.append(f"run {key}: {directory} and the target {target_dir} disagree on {', '.join(diff)}")
        target_goal_sets = _goal_sets(target_dir)
        for name, (path, doc) in goal_sets.items():
            if name in target_goal_sets and target_goal_sets[name][1] != doc:
                problems.append(f"goal set {name}: {path} and the target's differ")
        if problems:
            shown = "\n".join(f"  {p}" for p in problems[:20])
            more = f"\n  ... and {len(problems) - 20} more" if len(problems) > 20 else ""
            raise MergeError(f"merge refused, nothing was written ({len(problems)} problem(s)):\n{shown}{more}")

        # 2. write: rows (artifact first, as every commit) and goal sets (atomic renames)
        for key, (row, (traj, history), _) in runs.items():
            if key in present:
                report.runs_present += 1
                continue
            stored = target.commit(row, traj, cost_history=history)
            if stored["checksum"] != row["checksum"]:  # the artifact bytes are a function of the array
                raise MergeError(f"run {key}: the merged artifact's checksum differs from its source's")
            report.runs_added += 1
        gs_dir = target_dir / GOALSET_DIR
        for name, (path, _) in goal_sets.items():
            if name in target_goal_sets:
                report.goal_sets_present += 1
                continue
            gs_dir.mkdir(parents=True, exist_ok=True)
            tmp = gs_dir / f".{name}.{os.getpid()}.tmp"
            tmp.write_bytes(path.read_bytes())
            os.replace(tmp, gs_dir / name)
            report.goal_sets_added += 1
    finally:
        target.close()
    return report


@click.command("merge")
@click.argument("caches", nargs=-1, required=True, type=click.Path(file_okay=False, exists=True))
@click.option("--into", "into", required=True, type=click.Path(file_okay=False),
              help="The cache to merge into (created if needed).")
def merge_command(caches, into):
    """Merge experience caches (e.g. of `harness run --shard K/N` jobs) into one.

    Every artifact is verified against its checksum; a run or goal set two caches hold with
    different results refuses the whole merge (exit 2, nothing written).
    """
    r = merge_caches(list(caches), into)
    click.echo(f"merged {len(r.sources)} cache(s) into {into}: {r.runs_added} runs added, "
               f"{r.runs_present} already there; {r.goal_sets_added} goal sets added, "
               f"{r.goal_sets_present} already there")
