"""What a picture shows: the goals with their final costs, a method's choice (Figs. 4 and 7).

A :class:`Picture` lists the robot configurations to draw solid (with their tints), the
trajectory to ghost and the caption; :func:`render_picture` renders it with
:func:`harness.report.render.render_scene`. :func:`report_images` makes the pictures the HTML
report embeds.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from harness.report.render import (
    BEST_RGBA,
    CHOSEN_RGBA,
    DEFAULT_CAMERA,
    GHOST_RGBA,
    NATURAL_RGBA,
    UNCOLOURED_RGBA,
    WORST_RGBA,
    Camera,
    Rgba,
    annotate,
    cost_colours,
    render_scene,
)

log = logging.getLogger("harness")


@dataclass
class Picture:
    """The configurations, ghosts and caption of one picture (rendered by :func:`render_picture`)."""

    title: str
    configurations: list[tuple[np.ndarray, Rgba | None]]
    legend: list[tuple[str, Rgba | None]]
    ghosts: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)


def _as_q(value) -> np.ndarray:
    if isinstance(value, str):  # runs.csv holds goal_q as a JSON list
        value = json.loads(value)
    return np.asarray(value, dtype=float)


def situation_goals(situation, runs=None, goal_set=None):
    """The goals of one situation with the final cost Goal Set CHOMP reached from each.

    Costs come from the straight-line runs in ``runs`` (the run table, docs/design.md §6) whose
    ``situation_id`` and ``situation_key`` match ``situation``; a failed run's cost is NaN.
    Without such runs the goals come from ``goal_set`` with NaN costs.

    Returns
    -------
    goals : pandas.DataFrame
        Columns ``yaw_index``, ``yaw``, ``q`` (arrays), ``cost``, ``status``, ``run_key``.
    note : str
        Why the costs are missing, or ``""``.
    """
    import pandas as pd

    from harness.api import FAILED_STATUSES

    columns = ["yaw_index", "yaw", "q", "cost", "status", "run_key"]
    note = ""
    if runs is not None and len(runs):
        sel = runs[runs["situation_id"].astype(str) == situation.situation_id]
        if "situation_key" in sel.columns and len(sel):
            same = sel["situation_key"].astype(str) == situation.key()
            if not same.all():
                note = (f"the runs of {situation.situation_id} were made for different geometry "
                        "(the suite changed since that run)")
                sel = sel[same]
        if "init" in sel.columns:  # re-runs from a trajectory (nearest neighbour) are not goal costs
            sel = sel[sel["init"].astype(str) == "straight_line"]
        if len(sel):
            sel = sel.sort_values("yaw_index", kind="stable").drop_duplicates("yaw_index")
            cost = sel["cost"].to_numpy(dtype=float).copy()
            status = sel["status"].astype(str).to_numpy()
            cost[np.isin(status, list(FAILED_STATUSES))] = np.nan
            return pd.DataFrame({
                "yaw_index": sel["yaw_index"].astype(int).to_numpy(), "yaw": sel["yaw"].to_numpy(dtype=float),
                "q": [_as_q(v) for v in sel["goal_q"]], "cost": cost, "status": status,
                "run_key": sel["run_key"].astype(str).to_numpy(),
            }), note
        note = note or f"no optimizer runs of {situation.situation_id} in the run table"
    else:
        note = "no run table"
    if goal_set is None:
        return pd.DataFrame(columns=columns), note
    return pd.DataFrame({
        "yaw_index": [g.yaw_index for g in goal_set.goals], "yaw": [float(g.yaw) for g in goal_set.goals],
        "q": [np.asarray(g.q, dtype=float) for g in goal_set.goals], "cost": np.nan, "status": "",
        "run_key": "",
    }, columns=columns), note


def _best_row(goals):
    cost = goals["cost"].to_numpy(dtype=float)
    return None if not np.isfinite(cost).any() else goals.iloc[int(np.nanargmin(cost))]


def goals_picture(situation, goals, title: str, note: str = "") -> Picture:
    """The robot at its start and every goal, coloured by final cost (Fig. 4, left)."""
    start = np.asarray(situation.start, dtype=float)
    cost = goals["cost"].to_numpy(dtype=float)
    colours = cost_colours(cost)
    pic = Picture(title, [(start, None)] + [(q, c) for q, c in zip(goals["q"], colours)],
                  [("start configuration", NATURAL_RGBA)])
    ok = np.isfinite(cost)
    if ok.any():
        lo, hi = int(np.nanargmin(cost)), int(np.nanargmax(cost))
        yaw = goals["yaw_index"].to_numpy()
        pic.legend.append((f"best goal: yaw #{yaw[lo]}, final cost {cost[lo]:.4g}", BEST_RGBA))
        pic.legend.append((f"worst goal: yaw #{yaw[hi]}, final cost {cost[hi]:.4g}", WORST_RGBA))
        if not ok.all():
            pic.legend.append((f"{int((~ok).sum())} goals whose run failed", UNCOLOURED_RGBA))
    else:
        pic.legend.append((f"{len(goals)} goals", UNCOLOURED_RGBA))
        pic.notes.append(f"goals uncoloured: {note or 'no final costs'}")
    return pic


def choice_picture(situation, goals, choice, label: str, trajectory: np.ndarray | None, title: str,
                   all_goals: bool = False, note: str = "") -> Picture:
    """A method's chosen goal beside the best goal, with the chosen run's ghosted trajectory (Fig. 7).

    ``choice`` is one row of a choices table (``chosen_yaw_index`` -1: the method handed the
    optimizer a trajectory, so its final configuration stands for the choice).
    """
    start = np.asarray(situation.start, dtype=float)
    pic = Picture(title, [(start, None)], [("start configuration", NATURAL_RGBA)])
    if note:
        pic.notes.append(note)
    if all_goals and len(goals):
        for q, c in zip(goals["q"], cost_colours(goals["cost"].to_numpy(dtype=float))):
            pic.configurations.append((q, c))
        pic.legend.append(("every goal by final cost (green best, red worst)", None))
    best = _best_row(goals)
    chosen_yaw = int(choice["chosen_yaw_index"])
    chosen_cost = float(choice.get("chosen_cost", np.nan))
    loss = float(choice.get("loss_over_min_pct", np.nan))
    over = f"{loss:+.1f}% over the best" if np.isfinite(loss) else ""
    if _flag(choice.get("failed", False)):
        outcome = f"its run failed ({choice.get('status', '')}), scored as the worst goal: {over}"
    else:
        outcome = ", ".join(x for x in (f"final cost {chosen_cost:.4g}", over) if x)
    if _flag(choice.get("excluded", False)):
        pic.notes.append(f"{situation.situation_id} is excluded from the metric (no goal's run succeeded)")
    if best is not None:
        pic.configurations.append((best["q"], BEST_RGBA))
        pic.legend.append((f"best goal: yaw #{int(best['yaw_index'])}, final cost {float(best['cost']):.4g}",
                           BEST_RGBA))
    else:
        pic.notes.append("no goal of this situation has a final cost: the best goal is unknown")
    if chosen_yaw >= 0:
        match = goals[goals["yaw_index"] == chosen_yaw]
        if best is not None and chosen_yaw == int(best["yaw_index"]):
            pic.legend.append((f"{label} chose the best goal ({outcome})", BEST_RGBA))
        elif len(match):
            pic.configurations.append((match["q"].iloc[0], CHOSEN_RGBA))
            pic.legend.append((f"{label}'s goal: yaw #{chosen_yaw}, {outcome}", CHOSEN_RGBA))
        else:
            pic.notes.append(f"{label} chose yaw #{chosen_yaw}, which is not among the situation's goals")
    elif _flag(choice.get("excluded", False)):
        pass  # nothing was chosen: the situation could not be scored
    elif trajectory is not None:
        pic.configurations.append((np.asarray(trajectory)[-1], CHOSEN_RGBA))
        pic.legend.append((f"{label}'s run from a trajectory: final configuration, {outcome}", CHOSEN_RGBA))
    else:
        pic.notes.append(f"{label} started from a trajectory whose run is not in the store")
    if trajectory is not None:
        pic.ghosts = np.asarray(trajectory, dtype=float)
        pic.legend.append((f"{label}'s final trajectory (ghosts)", GHOST_RGBA))
    if str(choice.get("note", "") or "").strip() and str(choice.get("note")) != "nan":
        pic.notes.append(str(choice["note"]))
    return pic


def _flag(value) -> bool:
    """A boolean column value, also as read back from CSV ("True"/"False")."""
    return str(value).strip().lower() in ("true", "1")


def render_picture(picture: Picture, situation, robot, width: int = 960, height: int = 720,
                   camera: Camera = DEFAULT_CAMERA) -> np.ndarray:
    """Render a :class:`Picture` and write its caption into it."""
    rgb, _ = render_scene(situation, robot, picture.configurations, picture.ghosts, width, height, camera)
    return annotate(rgb, picture.title, picture.legend, picture.notes)


def load_trajectory(store, run_key) -> tuple[np.ndarray | None, str]:
    """A stored final trajectory, or ``None`` and why not (a picture is still worth drawing)."""
    from harness.errors import HarnessError

    key = str(run_key or "")
    if store is None or not key or key == "nan":
        return None, "" if store is not None else "no experience cache: trajectory not shown"
    try:
        return np.asarray(store.load_trajectory(key), dtype=float), ""
    except (HarnessError, KeyError, OSError, ValueError) as exc:
        return None, f"trajectory not shown: {exc}"


# ---------------------------------------------------------------------------------------------
# The report's pictures
# ---------------------------------------------------------------------------------------------
def _is_oracle(method: str) -> bool:
    """The oracle sees the outcomes: its choice is the best goal by definition, not worth a picture."""
    from harness.api import needs_outcomes
    from harness.errors import UnknownPluginError
    from harness.plugins import get_plugin_manager

    try:
        factory = get_plugin_manager().get("learners", method).factory
    except UnknownPluginError:  # results of a learner not installed here
        return method == "oracle"
    return needs_outcomes(factory)


def best_method(experiment):
    """The method (not the oracle) with the lowest mean loss over min; ``None`` if none was scored."""
    from harness.evaluation import mean_loss

    scored = [(mean_loss(m.choices), i, m) for i, m in enumerate(experiment.methods)
              if not _is_oracle(m.method)]
    scored = [s for s in scored if np.isfinite(s[0])]
    return min(scored, key=lambda s: (s[0], s[1]))[2] if scored else None


def representative_choice(choices):
    """The scored test situation whose loss over min is the median one (the lower middle on ties)."""
    loss = choices["loss_over_min_pct"].to_numpy(dtype=float)
    scored = choices[~choices["excluded"].astype(bool).to_numpy() & np.isfinite(loss)]
    if not len(scored):
        return None
    order = np.argsort(scored["loss_over_min_pct"].to_numpy(dtype=float), kind="stable")
    return scored.iloc[int(order[(len(order) - 1) // 2])]


def report_images(worlds_by_split, runs, experiments, store, robot, suite, width: int = 960,
                  height: int = 720) -> Mapping[str, bytes]:
    """The PNGs the HTML report embeds (``write_outputs(extra_images=...)``), by file name; inside
    :func:`harness.offload.render_process` they are drawn in its child process while the caller
    goes on, and reading one waits for it (:class:`harness.offload.PendingImages`).

    * ``fig7_<experiment>.png`` per experiment: the test situation with the median loss of the
      best method (lowest mean loss over min, the oracle aside), its chosen goal beside the best
      goal and the chosen run's ghosted trajectory (the paper's Fig. 7);
    * ``fig4_scene.png``: the situation of the polar cost plot (``suite.report.polar_situation``
      of the first experiment's test split) with every goal coloured by its final cost (Fig. 4,
      left).

    A picture whose data does not exist is left out (logged), never drawn from made-up data.
    """
    from harness.offload import PendingImages, submit_png  # in a child process inside render_process()

    images = PendingImages()
    specs = {e.name: e for e in suite.experiments}
    for exp in experiments:
        spec = specs.get(exp.name)
        if spec is None:
            continue
        worlds = {w.situation.situation_id: w for w in worlds_by_split.get(spec.test, [])}
        method = best_method(exp)
        choice = representative_choice(method.choices) if method is not None else None
        if choice is None or str(choice["situation_id"]) not in worlds:
            log.warning("report: no scored test situation to picture for experiment %s", exp.name)
            continue
        w = worlds[str(choice["situation_id"])]
        goals, note = situation_goals(w.situation, runs, w.goal_set)
        trajectory, why = load_trajectory(store, choice.get("run_key"))
        title = f"{exp.name}: {w.situation.situation_id}, median loss of {method.label}"
        pic = choice_picture(w.situation, goals, choice, method.label, trajectory, title, note=why)
        images.add(f"fig7_{exp.name}.png", submit_png(pic, w.situation, robot, width, height))
    if suite.experiments:
        split, index = suite.experiments[0].test, suite.report.polar_situation
        ws = worlds_by_split.get(split, [])
        if index < len(ws):
            w = ws[index]
            goals, note = situation_goals(w.situation, runs, w.goal_set)
            title = f"{w.situation.situation_id}: every goal by final cost"
            pic = goals_picture(w.situation, goals, title, note)
            images.add("fig4_scene.png", submit_png(pic, w.situation, robot, width, height))
        else:
            log.warning("report: polar_situation %d is outside split %s (%d situations)",
                        index, split, len(ws))
    return images
