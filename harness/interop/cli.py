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
@click.option("--out", "out_path", type=click.Path(), default=None,
              help="Directory for situations.json and suite.yaml (default: FILE's stem + '-suite' beside it); "
                   "a path ending in .json writes only that situations file.")
@click.option("--train", default=None, help="Problem set that trains (default: the file's first).")
@click.option("--validation", default=None,
              help="Problem set that validates (default: the middle one of exactly three, else none).")
@click.option("--test", default=None, help="Problem set that tests (default: the file's last).")
def import_robometrics(file, robot, yaw_samples, ik_restarts, out_path, train, validation, test):
    """Build a suite of fixed situations from a robometrics problem FILE: DIR/situations.json (its
    situations and goal sets; our IK builds a goal set where a problem has no goal_ik) and
    DIR/suite.yaml (one experiment on them, every built-in method), ready for `harness run`."""
    import yaml

    from harness.interop.imported_suite import DEFAULT_MIN_GOALS, choose_sets, suite_document, suite_name
    from harness.interop.robometrics import load_problems, situations_from_problems
    from harness.interop.situations_file import payload_of
    from harness.world.robot import available_robots, load_robot

    if robot not in available_robots():
        raise BadInputError(f"unknown robot {robot!r}; known: {', '.join(available_robots())}")
    doc = load_problems(file)
    situations_only = out_path is not None and Path(out_path).suffix == ".json"
    roles = None if situations_only else choose_sets([str(s) for s in doc], train, validation, test)
    splits, height, notes = situations_from_problems(doc, load_robot(robot), yaw_samples, ik_restarts,
                                                     source=str(file))
    payload = json.dumps(payload_of(splits, robot, yaw_samples, height)) + "\n"
    for note in notes:
        click.echo(f"note: {note}", err=True)
    n = sum(len(v) for v in splits.values())
    goals = sum(len(f.goals) for v in splits.values() for f in v)
    if situations_only:
        Path(out_path).write_text(payload, "utf-8")
        click.echo(f"wrote {out_path}: {n} situations, {goals} goals, splits {', '.join(splits)}")
        return
    train, validation, test = roles
    used = [f for s in dict.fromkeys(r for r in roles if r) for f in splits[s]]
    if not used:
        raise BadInputError(f"{file}: the problem sets {', '.join(r for r in roles if r)} hold no valid problem")
    fewest = min(len(f.goals) for f in used)
    min_goals = max(1, min(DEFAULT_MIN_GOALS, fewest))
    if min_goals < DEFAULT_MIN_GOALS:
        click.echo(f"note: a situation has only {fewest} goal(s); the suite's task.goal_set.min_goals is "
                   f"{min_goals}", err=True)
    out = Path(out_path) if out_path else Path(file).with_name(f"{Path(file).stem}-suite")
    out.mkdir(parents=True, exist_ok=True)
    (out / "situations.json").write_text(payload, "utf-8")
    suite = suite_document(suite_name(Path(file).stem), Path(file).name, robot, yaw_samples, height,
                           ik_restarts, min_goals, train, validation, test)
    (out / "suite.yaml").write_text(yaml.safe_dump(suite, sort_keys=False), "utf-8")
    click.echo(f"problem sets: train {train!r}, validation {validation!r}, test {test!r}")
    click.echo(f"wrote {out / 'situations.json'}: {n} situations, {goals} goals, splits {', '.join(splits)}")
    click.echo(f"wrote {out / 'suite.yaml'}: run it with `harness run {out / 'suite.yaml'}`")
