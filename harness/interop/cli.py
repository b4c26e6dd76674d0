"""``harness export robometrics RUN_DIR`` and ``harness import robometrics FILE`` (issue 18 item 2)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from harness.errors import BadInputError


@click.group("export")
def export_group():
    """Write a run's situations in another tool's format."""


@export_group.command("robometrics")
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option("--out", "out_file", type=click.Path(dir_okay=False), default=None,
              help="Output file (default: RUN_DIR/robometrics.yaml; .json writes JSON).")
@click.option("--split", "splits", multiple=True, help="Only these splits (default: every split of the run).")
def export_robometrics(run_dir, out_file, splits):
    """Write RUN_DIR's situations and goal sets as robometrics / cuRobo problems."""
    import yaml

    from harness.interop.robometrics import export_problems
    from harness.interop.situations_file import read_situations
    from harness.world.robot import load_robot

    path = Path(run_dir) / "situations.json"
    if not path.exists():
        raise BadInputError(f"{path}: missing; it is written by `harness run` (this run predates it)")
    header, by_split = read_situations(path)
    unknown = [s for s in splits if s not in by_split]
    if unknown:
        raise BadInputError(f"{path}: no split {unknown[0]!r}; it has {', '.join(by_split)}")
    chosen = {s: by_split[s] for s in (splits or by_split)}
    problems = export_problems(chosen, load_robot(header["robot"]))
    out = Path(out_file) if out_file else Path(run_dir) / "robometrics.yaml"
    text = json.dumps(problems, indent=1) if out.suffix == ".json" else yaml.safe_dump(problems, sort_keys=False)
    out.write_text(text, "utf-8")
    n = sum(len(v) for v in problems.values())
    click.echo(f"wrote {out}: {n} problems in {len(problems)} problem sets ({', '.join(problems)})")


@click.group("import")
def import_group():
    """Read situations from another tool's format."""


@import_group.command("robometrics")
@click.argument("file", type=click.Path(dir_okay=False, exists=True))
@click.option("--robot", default="panda", show_default=True, help="Robot the problems are for.")
@click.option("--yaw-samples", type=click.IntRange(1, 64), default=16, show_default=True,
              help="Grasp yaw discretisation of the goal sets.")
@click.option("--ik-restarts", type=click.IntRange(1, 64), default=6, show_default=True,
              help="IK seeds per yaw when a problem has no goal_ik.")
@click.option("--out", "out_file", type=click.Path(dir_okay=False), default=None,
              help="Situations file to write (default: FILE with .situations.json).")
def import_robometrics(file, robot, yaw_samples, ik_restarts, out_file):
    """Build fixed situations and goal sets from a robometrics problem FILE (situations.json format)."""
    from harness.interop.robometrics import load_problems, situations_from_problems
    from harness.interop.situations_file import payload_of
    from harness.world.robot import available_robots, load_robot

    if robot not in available_robots():
        raise BadInputError(f"unknown robot {robot!r}; known: {', '.join(available_robots())}")
    splits, height, notes = situations_from_problems(load_problems(file), load_robot(robot), yaw_samples,
                                                     ik_restarts, source=str(file))
    out = Path(out_file) if out_file else Path(file).with_suffix(".situations.json")
    out.write_text(json.dumps(payload_of(splits, robot, yaw_samples, height)) + "\n", "utf-8")
    for note in notes:
        click.echo(f"note: {note}", err=True)
    n = sum(len(v) for v in splits.values())
    goals = sum(len(f.goals) for v in splits.values() for f in v)
    click.echo(f"wrote {out}: {n} situations, {goals} goals, splits {', '.join(splits)}")
