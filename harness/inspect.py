"""``harness inspect SUITE``: the situations a suite defines and their goal sets, before any run.

Per split: the number of situations, goals per situation (mean, min, max) and dropped goals by
reason; or one situation in full (``--split NAME --situation I``): the robot, start, target,
table, obstacles and goals, in metres and radians in the robot base frame (issue 3, item 5).
"""

from __future__ import annotations

import json
from collections import Counter

import click
import numpy as np

from harness.errors import BadInputError


def inspect_suite(suite, robot=None, split: str | None = None, situation: int | None = None) -> dict:
    """Summary of every split the suite defines, or one situation with its goals.

    Returns ``{"splits": {NAME: {"situations": N, "goals_per_situation": {"mean", "min", "max"},
    "dropped": {REASON: N}}}}``, or, with ``split`` and ``situation``, the situation's
    :meth:`~harness.world.situations.Situation.to_dict` plus ``goals``:
    ``[{"yaw_index", "yaw", "q"}]``. Situations are built as ``harness run`` builds them
    (:mod:`harness.world.builder`): one keeping fewer than ``min_goals`` goals is redrawn, and
    ``redrawn`` counts them.
    """
    from harness.store import default_cache_dir
    from harness.world.builder import build_world
    from harness.world.robot import load_robot
    from harness.world.situations import check_split

    robot = robot if robot is not None else load_robot(suite.robot)
    goal_spec = suite.task.goal_set
    cache = default_cache_dir() / "goalsets"
    if situation is not None or split is not None:
        if split is None or situation is None:
            raise BadInputError("inspect: --split and --situation go together")
        if split not in suite.splits:
            raise BadInputError(f"inspect: the suite has no split {split!r} (splits: {', '.join(suite.splits)})")
        spec = suite.splits[split]
        if not 0 <= situation < spec.count:
            raise BadInputError(f"inspect: split {split!r} has situations 0..{spec.count - 1}, not {situation}")
        check_split(split, spec, robot)
        w = build_world(split, spec, situation, robot, goal_spec, cache)
        out = w.situation.to_dict()
        out["goals"] = [{"yaw_index": g.yaw_index, "yaw": g.yaw, "q": [float(v) for v in g.q]}
                        for g in w.goal_set.goals]
        return out
    splits = {}
    for name, spec in suite.splits.items():
        counts, dropped, redrawn = [], Counter(), 0
        check_split(name, spec, robot)
        for i in range(spec.count):
            w = build_world(name, spec, i, robot, goal_spec, cache)
            counts.append(len(w.goal_set.goals))
            dropped.update(w.goal_set.dropped.values())
            redrawn += w.redraws > 0
        splits[name] = {
            "situations": len(counts),
            "goals_per_situation": {"mean": float(np.mean(counts)), "min": int(min(counts)), "max": int(max(counts))},
            "dropped": dict(sorted(dropped.items())),
            "redrawn": redrawn,
        }
    return {"splits": splits}


def _print_table(result: dict, suite) -> None:
    from rich.console import Console
    from rich.table import Table

    # the table folds the clutter objects into one column (the JSON keeps them apart)
    def kind(reason: str) -> str:
        return "clutter" if reason.startswith("collision:obstacle_") else reason.replace("collision:", "")

    kinds = sorted({kind(r) for s in result["splits"].values() for r in s["dropped"]})
    table = Table(title=f"{suite.name}: goals per situation ({suite.task.goal_set.yaw_samples} yaw samples) "
                        f"and dropped goals by reason")
    for col in ("split", "situations", "mean", "min", "max", *kinds):
        table.add_column(col, justify="left" if col == "split" else "right")
    for name, s in result["splits"].items():
        g = s["goals_per_situation"]
        by_kind = Counter()
        for r, n in s["dropped"].items():
            by_kind[kind(r)] += n
        table.add_row(name, str(s["situations"]), f"{g['mean']:.2f}", str(g["min"]), str(g["max"]),
                      *(str(by_kind.get(k, 0)) for k in kinds))
    Console().print(table)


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
def inspect_command(suite, split, situation, as_json):
    """Sample SUITE's situations and goal sets and summarise them (nothing is optimised)."""
    from harness.suite import load_suite

    s = load_suite(suite)
    result = inspect_suite(s, split=split, situation=situation)
    if as_json:
        click.echo(json.dumps(result, indent=2))
    elif "splits" in result:
        _print_table(result, s)
    else:
        _print_situation(result)
