"""``harness render SUITE --split NAME --situation I [--method M] [--goals] --out FILE.png``.

Reads the situation and its goal set from the suite and ``--cache`` (built by
:func:`harness.worlds.build_world`, exactly as ``harness run`` builds them), the final costs from
the run directory's ``runs.csv``, a method's choice from its ``choices.csv`` and the chosen run's
trajectory from the same cache, then renders offscreen
(:mod:`harness.report.render`) or, with ``--gui``, opens pybullet's GUI and replays the trajectory.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import click
import numpy as np

from harness.errors import BadInputError
from harness.report.pictures import (
    Picture,
    choice_picture,
    goals_picture,
    load_trajectory,
    render_picture,
    situation_goals,
)
from harness.report.render import (
    DEFAULT_CAMERA,
    MIN_HEIGHT,
    MIN_WIDTH,
    NATURAL_RGBA,
    Camera,
    build_bodies,
    get_configuration,
    ghost_waypoints,
    set_configuration,
    to_png,
)


def _read_table(run_dir: Path, name: str):
    import pandas as pd

    csv, parquet = run_dir / f"{name}.csv", run_dir / f"{name}.parquet"
    try:
        if csv.is_file():
            return pd.read_csv(csv, keep_default_na=True)
        if parquet.is_file():
            return pd.read_parquet(parquet)
    except (OSError, ValueError) as exc:  # pandas' parser errors are ValueErrors
        raise BadInputError(f"cannot read {csv if csv.is_file() else parquet}: {exc}") from None
    return None


def _parse_method(method: str) -> tuple[str, str | None]:
    """``"ioc"`` -> ("ioc", None); ``"ioc:data_efficient"`` or ``"ioc (data_efficient)"`` -> ("ioc", ...)."""
    text = method.strip()
    if text.endswith(")") and " (" in text:
        name, variant = text[:-1].split(" (", 1)
        return name.strip(), variant.strip()
    name, _, variant = text.partition(":")
    return name.strip(), (variant.strip() or None)


def select_choice(choices, method: str, situation_id: str, experiment: str | None, where: str):
    """The one row of ``choices.csv`` for ``method`` in ``situation_id``; a clear error otherwise."""
    name, variant = _parse_method(method)
    c = choices.copy()
    c["variant"] = c["variant"].fillna("").astype(str) if "variant" in c.columns else ""
    labels = sorted({m if not v else f"{m}:{v}" for m, v in zip(c["method"].astype(str), c["variant"])})
    sel = c[c["method"].astype(str) == name]
    if variant is not None:
        sel = sel[sel["variant"] == variant]
    if not len(sel):
        raise BadInputError(f"{where} has no method {method!r}; it has: {', '.join(labels) or 'none'}")
    if variant is None and sel["variant"].nunique() > 1:
        options = ", ".join(f"{name}:{v}" for v in sorted(sel["variant"].unique()))
        raise BadInputError(f"method {name!r} has several variants in {where}; name one: {options}")
    if experiment is not None:
        if "experiment" not in sel.columns or not (sel["experiment"].astype(str) == experiment).any():
            have = sorted(set(sel["experiment"].astype(str))) if "experiment" in sel.columns else []
            raise BadInputError(f"{where} has no experiment {experiment!r} for {method!r}; it has: "
                                f"{', '.join(have) or 'none'}")
        sel = sel[sel["experiment"].astype(str) == experiment]
    here = sel[sel["situation_id"].astype(str) == situation_id]
    if not len(here):
        tested = sorted({s.rsplit("/", 1)[0] for s in sel["situation_id"].astype(str)})
        raise BadInputError(f"{method!r} made no choice in {situation_id} ({where}); it chose in the test "
                            f"situations of split(s): {', '.join(tested) or 'none'}")
    if "experiment" in here.columns and here["experiment"].nunique() > 1:
        names = ", ".join(sorted(here["experiment"].astype(str).unique()))
        raise BadInputError(f"{situation_id} is a test situation of several experiments in {where}; pass "
                            f"--experiment with one of: {names}")
    return here.iloc[0]


def _open_store(cache_dir):
    """The experience store if its directory exists (rendering never creates a cache)."""
    from harness.store import Store

    path = _cache_root(cache_dir)
    if not path.is_dir():
        return None, f"no experience cache at {path}: trajectory not shown"
    return Store.open(path), ""


def check_situation(suite, split: str, index: int, where: str) -> None:
    """A clear error for a split the suite lacks or a situation index outside it."""
    if split not in suite.splits:
        raise BadInputError(f"{where}: no split {split!r}; splits: {', '.join(suite.splits)}")
    count = suite.splits[split].count
    if not 0 <= index < count:
        raise BadInputError(f"situation {index} is out of range: split {split!r} of {where} has {count} "
                            f"situations (0..{count - 1})")


def _cache_root(cache_dir) -> Path:
    from harness.store import default_cache_dir

    return Path(cache_dir).expanduser() if cache_dir else default_cache_dir()


def build_cli_picture(suite, world, robot, method: str | None, goals_flag: bool, run_dir: Path,
                      cache_dir, experiment: str | None) -> Picture:
    """What ``harness render`` shows (see :data:`render_command`) of ``world``
    (a :class:`harness.worlds.World`: the situation with the goal set ``harness run`` used)."""
    situation = world.situation
    sid = situation.situation_id
    runs = _read_table(run_dir, "runs") if run_dir.is_dir() else None
    if method is None:
        if not goals_flag:
            return Picture(f"{suite.name}: {sid}, start configuration",
                           [(np.asarray(situation.start, dtype=float), None)],
                           [("start configuration", NATURAL_RGBA)])
        goals, note = situation_goals(situation, runs)
        if not len(goals):  # no runs to read the goals from: solve the IK as the run would
            if runs is None:
                note = f"no runs.csv in {run_dir} (pass --run DIR of a finished run)"
            goals, _ = situation_goals(situation, None, world.goal_set)
        return goals_picture(situation, goals, f"{suite.name}: {sid}, every goal by final cost", note)

    choices = _read_table(run_dir, "choices") if run_dir.is_dir() else None
    if choices is None:
        raise BadInputError(f"--method needs the run directory of a finished `harness run`: {run_dir} has no "
                            "choices.csv (pass --run DIR)")
    choice = select_choice(choices, method, sid, experiment, str(run_dir / "choices.csv"))
    goals, note = situation_goals(situation, runs)
    if not len(goals):
        raise BadInputError(f"{run_dir} has no optimizer runs of {sid} matching the suite ({note}); "
                            "was the suite changed after the run?")
    store, why = _open_store(cache_dir)
    try:
        trajectory, why2 = load_trajectory(store, choice.get("run_key")) if store is not None else (None, why)
    finally:
        if store is not None:
            store.close()
    name, variant = _parse_method(method)
    variant = variant or str(choice.get("variant", ""))  # select_choice made a missing variant ""
    label = f"{name} ({variant})" if variant else name
    exp = f"{choice['experiment']}: " if "experiment" in choice.index else ""
    return choice_picture(situation, goals, choice, label, trajectory, f"{suite.name} {exp}{sid}, {label}",
                          all_goals=goals_flag, note=why2)


def _has_display() -> bool:
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True  # macOS and Windows always have a window system


def show_gui(situation, robot, picture: Picture, camera: Camera = DEFAULT_CAMERA,
             step_s: float = 0.04, replays: int | None = None) -> np.ndarray | None:
    """pybullet's GUI with the picture's scene; the robot at its start replays the ghosted trajectory.

    The replay repeats ``replays`` times, or until the window is closed (or Ctrl-C) when None.
    Returns the configuration the replayed robot was left in (None if the window was closed).
    """
    import pybullet as p

    if not _has_display():
        raise BadInputError("--gui needs a display (DISPLAY or WAYLAND_DISPLAY is not set); "
                            "render to a file with --out instead")
    client = p.connect(p.GUI)
    if client < 0:
        raise BadInputError("pybullet could not open its GUI window on this display")
    shown = None
    try:
        p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=client)
        ids = build_bodies(p, client, situation, robot, picture.configurations, camera=camera)
        view = np.asarray(camera.eye) - np.asarray(camera.target)
        dist = float(np.linalg.norm(view))
        p.resetDebugVisualizerCamera(
            cameraDistance=dist, cameraYaw=float(np.degrees(np.arctan2(view[1], view[0]))) + 90.0,
            cameraPitch=-float(np.degrees(np.arcsin(view[2] / dist))),
            cameraTargetPosition=list(camera.target),
            physicsClientId=client,
        )
        y = 1.0
        for label, _ in picture.legend + [(n, None) for n in picture.notes]:
            p.addUserDebugText(label, [0.0, 0.9, y], textSize=1.1, textColorRGB=[0.1, 0.1, 0.1],
                               physicsClientId=client)
            y -= 0.06
        trajectory = picture.ghosts
        done = 0
        while p.isConnected(physicsClientId=client) and (replays is None or done < replays):
            done += 1
            if trajectory is None:
                time.sleep(0.1)
                continue
            for q in list(trajectory) + [trajectory[-1]] * 25:  # hold the final configuration a moment
                if not p.isConnected(physicsClientId=client):
                    break
                set_configuration(p, client, ids.robots[0], robot, q)
                time.sleep(step_s)
        if p.isConnected(physicsClientId=client):
            shown = get_configuration(p, client, ids.robots[0], robot)
    except (KeyboardInterrupt, p.error):  # closing the window ends the replay
        pass
    finally:
        if p.isConnected(physicsClientId=client):
            p.disconnect(physicsClientId=client)
    return shown


def _render_main(suite_path, split, index, method, experiment, goals_flag, run_dir, cache_dir, gui, out,
                 width, height, strict_plugins) -> None:
    from harness.plugins import get_plugin_manager
    from harness.suite import load_suite

    if out is None and not gui:
        raise BadInputError("harness render needs --out FILE.png (or --gui to look at the scene)")
    if out is not None and Path(out).suffix.lower() != ".png":
        raise BadInputError(f"--out {out}: the picture is written as PNG; name it FILE.png")
    if gui and not _has_display():  # before any slow work
        raise BadInputError("--gui needs a display (DISPLAY or WAYLAND_DISPLAY is not set); "
                            "render to a file with --out instead")
    # lazy: only the plugin modules the suite names are imported (torch only if a neural net is fitted)
    suite = load_suite(suite_path, plugins=get_plugin_manager(strict=strict_plugins or None, lazy=True))
    check_situation(suite, split, index, suite_path)  # before the robot model, slow to import, loads
    from harness.world.robot import available_robots, load_robot

    if suite.robot not in available_robots():
        known = ", ".join(available_robots())
        raise BadInputError(f"{suite_path}: unknown robot {suite.robot!r}; known: {known}")
    robot = load_robot(suite.robot)
    from harness.worlds import build_world

    # the situation and goal set exactly as `harness run` built them, from the same --cache
    world = build_world(suite, robot, split, index, _cache_root(cache_dir))
    situation = world.situation
    run = Path(run_dir) if run_dir else Path("runs") / suite.name
    if method is not None and not run.is_dir():
        raise BadInputError(f"--method needs the run directory of a finished `harness run`; {run} does not "
                            "exist (pass --run DIR)")
    picture = build_cli_picture(suite, world, robot, method, goals_flag, run, cache_dir, experiment)
    if out is not None:
        t0 = time.perf_counter()
        rgb = render_picture(picture, situation, robot, width, height)
        out_path = Path(out)
        out_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = out_path.with_name(f".{out_path.name}.tmp{os.getpid()}")
        tmp.write_bytes(to_png(rgb))
        os.replace(tmp, out_path)
        click.echo(f"wrote {out_path} ({width}x{height}, {len(picture.configurations)} robot configurations, "
                   f"{0 if picture.ghosts is None else len(ghost_waypoints(picture.ghosts))} ghosts, "
                   f"{time.perf_counter() - t0:.1f} s)")
    for note in picture.notes:
        click.echo(f"note: {note}", err=True)
    if gui:
        show_gui(situation, robot, picture)


@click.command("render")
@click.argument("suite", type=click.Path(dir_okay=False))
@click.option("--split", required=True, help="Split of the situation.")
@click.option("--situation", "index", type=int, required=True, help="Index of the situation in the split.")
@click.option("--method", default=None,
              help='Show this method\'s chosen goal beside the best goal: "ioc" or "ioc:data_efficient".')
@click.option("--experiment", default=None,
              help="Experiment whose choice to show, when the split is tested by several.")
@click.option("--goals", "goals_flag", is_flag=True,
              help="Show every goal, coloured by final cost (best green, worst red).")
@click.option("--run", "run_dir", type=click.Path(file_okay=False), default=None,
              help="Run directory with runs.csv and choices.csv (default: runs/<suite name>).")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), envvar="HARNESS_CACHE", default=None,
              help="The run's cache: its goal sets and trajectories (default: $HARNESS_CACHE or the user cache).")
@click.option("--gui", is_flag=True, help="Open pybullet's GUI with the scene and replay the trajectory.")
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="PNG file to write.")
@click.option("--width", type=click.IntRange(min=MIN_WIDTH), default=960, show_default=True)
@click.option("--height", type=click.IntRange(min=MIN_HEIGHT), default=720, show_default=True)
@click.option("--strict-plugins", is_flag=True, envvar="HARNESS_STRICT_PLUGINS",
              help="A plugin that fails to import is fatal (also HARNESS_STRICT_PLUGINS=1).")
def render_command(suite, split, index, method, experiment, goals_flag, run_dir, cache_dir, gui, out,
                   width, height, strict_plugins):
    """Picture one situation of SUITE: the table, the bottle, the clutter and the robot.

    Without --method: the robot at its start (with --goals, every goal coloured by the final
    cost of the run started from it, read from the run directory's runs.csv). With --method:
    the method's chosen goal (blue) beside the best goal (green) and ghosted waypoints of the
    chosen run's final trajectory. The fixed camera looks at the table from its front-right
    corner (harness.report.render.DEFAULT_CAMERA); pybullet's TinyRenderer needs no display.
    """
    _render_main(suite, split, index, method, experiment, goals_flag, run_dir, cache_dir, gui, out,
                 width, height, strict_plugins)
