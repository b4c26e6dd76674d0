"""``harness inspect SUITE``: the situations a suite defines and their goal sets, before any run.

Per split: the number of situations, goals per situation (mean, min, max), how much of the goal
set survives, and dropped goals by reason; or one situation in full (``--split NAME --situation
I``): the robot, start, target, table, obstacles and goals, in metres and radians in the robot
base frame. Worlds are built by :mod:`harness.worlds`, exactly as ``harness run`` builds them,
from the goal-set cache under ``--cache`` (the run cache; ``$HARNESS_CACHE``, default
``~/.cache/goalset-harness``).

The shares are means over a split's situations of a per-situation fraction of its K yaw samples:

* ``kept_share`` — goals kept (collision-free IK);
* ``reachable_share`` — yaw samples that are not dropped as ``unreachable``, i.e. for which IK
  found a grasp pose the arm can take at all. A sample blocked by clutter, the table or the target
  is dropped under that collision instead, so this is the reachability before clutter is
  considered, the quantity the paper suites are placed for (issue 14 item 3: at least 75 %);
* ``dropped_share`` — per drop reason.

Situations that were redrawn for keeping fewer than ``min_goals`` goals count with the draw that
was kept (``redrawn`` says how many).
"""

from __future__ import annotations

import json
from collections import Counter

import click
import numpy as np

from harness.errors import BadInputError

UNREACHABLE = "unreachable"


def _split_summary(worlds, yaw_samples: int) -> dict:
    counts = [len(w.goal_set.goals) for w in worlds]
    dropped = Counter(r for w in worlds for r in w.goal_set.dropped.values())
    per_reason = {r: float(np.mean([sum(v == r for v in w.goal_set.dropped.values()) / yaw_samples for w in worlds]))
                  for r in dropped}
    return {
        "situations": len(counts),
        "goals_per_situation": {"mean": float(np.mean(counts)), "min": int(min(counts)), "max": int(max(counts))},
        "yaw_samples": yaw_samples,
        "kept_share": float(np.mean([n / yaw_samples for n in counts])),
        "reachable_share": 1.0 - per_reason.get(UNREACHABLE, 0.0),
        "dropped": dict(sorted(dropped.items())),
        "dropped_share": dict(sorted(per_reason.items())),
        "redrawn": int(sum(w.redraws > 0 for w in worlds)),
    }


def inspect_suite(suite, robot=None, split: str | None = None, situation: int | None = None,
                  cache_dir=None) -> dict:
    """Summary of every split the suite defines, or one situation with its goals.

    Returns ``{"splits": {NAME: {"situations", "goals_per_situation": {"mean", "min", "max"},
    "yaw_samples", "kept_share", "reachable_share", "dropped": {REASON: N}, "dropped_share":
    {REASON: share}, "redrawn"}}}`` (see the module docstring), or, with ``split`` and
    ``situation``, the situation's :meth:`~harness.world.situations.Situation.to_dict` plus
    ``goals``: ``[{"yaw_index", "yaw", "q"}]``. ``cache_dir`` is the run cache whose goal sets are
    read and written (None: none).
    """
    from harness.world.robot import load_robot
    from harness.worlds import build_world, build_worlds

    robot = robot if robot is not None else load_robot(suite.robot)
    if situation is not None or split is not None:
        if split is None or situation is None:
            raise BadInputError("inspect: --split and --situation go together")
        if split not in suite.splits:
            raise BadInputError(f"inspect: the suite has no split {split!r} (splits: {', '.join(suite.splits)})")
        spec = suite.splits[split]
        if not 0 <= situation < spec.count:
            raise BadInputError(f"inspect: split {split!r} has situations 0..{spec.count - 1}, not {situation}")
        w = build_world(suite, robot, split, situation, cache_dir)
        out = w.situation.to_dict()
        out["goals"] = [{"yaw_index": g.yaw_index, "yaw": g.yaw, "q": [float(v) for v in g.q]}
                        for g in w.goal_set.goals]
        return out
    worlds = build_worlds(suite, robot, cache_dir, splits=list(suite.splits))
    k = suite.task.goal_set.yaw_samples
    return {"splits": {name: _split_summary(ws, k) for name, ws in worlds.items()}}


def _print_table(result: dict, suite) -> None:
    from rich.console import Console
    from rich.table import Table

    # the table folds the clutter objects into one column (the JSON keeps them apart)
    def kind(reason: str) -> str:
        return "clutter" if reason.startswith("collision:obstacle_") else reason.replace("collision:", "")

    kinds = sorted({kind(r) for s in result["splits"].values() for r in s["dropped"]})
    table = Table(title=f"{suite.name}: goals per situation ({suite.task.goal_set.yaw_samples} yaw samples) "
                        f"and dropped goals by reason")
    for col in ("split", "situations", "mean", "min", "max", "kept %", "reachable %", *kinds):
        table.add_column(col, justify="left" if col == "split" else "right")
    for name, s in result["splits"].items():
        g = s["goals_per_situation"]
        by_kind = Counter()
        for r, n in s["dropped"].items():
            by_kind[kind(r)] += n
        table.add_row(name, str(s["situations"]), f"{g['mean']:.2f}", str(g["min"]), str(g["max"]),
                      f"{100 * s['kept_share']:.0f}", f"{100 * s['reachable_share']:.0f}",
                      *(str(by_kind.get(k, 0)) for k in kinds))
    console = Console()
    console.print(table)
    console.print("kept %: goals kept per yaw sample; reachable %: yaw samples not dropped as unreachable "
                  "(IK reachability before clutter); means over situations. Other columns: dropped goals.")


def _print_situation(result: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    t = result["target"]
    console.print(f"[bold]{result['split']}/{result['index']}[/bold]  robot {result['robot']}")
    console.print("start  " + " ".join(f"{v:+.3f}" for v in result["start"]))
    console.print(f"target cylinder r={t['radius']:.3f} h={t['height']:.3f} at "
                  + " ".join(f"{v:.3f}" for v in t["position"]))
    for i, o in enumerate(result["obstacles"]):
        dims = (f"size {' '.join(f'{v:.3f}' for v in o['size'])}" if o["type"] == "box"
                else f"r={o['radius']:.3f} h={o['height']:.3f}")
        console.print(f"obstacle_{i} {o['type']} {dims} at " + " ".join(f"{v:.3f}" for v in o["position"]))
    table = Table(title=f"{len(result['goals'])} goals")
    for col in ("yaw index", "yaw (deg)", "q"):
        table.add_column(col)
    for g in result["goals"]:
        table.add_row(str(g["yaw_index"]), f"{np.degrees(g['yaw']):.1f}", " ".join(f"{v:+.3f}" for v in g["q"]))
    console.print(table)


@click.command("inspect")
@click.argument("suite", type=click.Path(dir_okay=False))
@click.option("--split", default=None, help="Show one situation of this split (with --situation).")
@click.option("--situation", type=int, default=None, help="Index of the situation within --split.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), envvar="HARNESS_CACHE", default=None,
              help="Cache whose goal sets are read and written, as `harness run` uses it "
                   "(default: $HARNESS_CACHE or the user cache directory).")
def inspect_command(suite, split, situation, as_json, cache_dir):
    """Sample SUITE's situations and goal sets and summarise them (nothing is optimised)."""
    from harness.store import default_cache_dir
    from harness.suite import load_suite

    s = load_suite(suite)
    result = inspect_suite(s, split=split, situation=situation, cache_dir=cache_dir or default_cache_dir())
    if as_json:
        click.echo(json.dumps(result, indent=2))
    elif "splits" in result:
        _print_table(result, s)
    else:
        _print_situation(result)
