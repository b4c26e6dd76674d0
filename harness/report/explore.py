"""What the explorable report and the OMPL progress data need from a finished run (issue 18).

The run directory's tables (``choices.csv``, ``runs.csv``) say *which* run each method chose; the
report's per-situation browser and 3-D view also need the scene, the goals by cost and the chosen
trajectories, and the OMPL log's progress block needs the chosen runs' cost per iteration. Those
live in the experience store and the worlds, which only the pipeline holds, so the pipeline
collects them once, here, into one JSON-serialisable :class:`ReportData` before the store closes.

The robot travels as its :class:`~harness.world.robot.KinematicChain` (joint placements, axes and
the collision spheres in their joints' frames) and each chosen trajectory as joint values, so the
page computes the spheres' forward kinematics itself: a few kB per trajectory instead of the
spheres' positions at every waypoint.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

log = logging.getLogger("harness.report")

#: Waypoints kept per chosen trajectory in the page (evenly spaced, first and last always kept).
MAX_WAYPOINTS = 24
DIGITS = 4  # joint values in the page, radians: 1e-4 rad is far below anything visible


@dataclass
class ReportData:
    """``cost_histories``: run key -> cost per iteration; ``explore``: the page's scene data;
    ``situations``: every used split's situations with their goal sets (``situations.json``)."""

    cost_histories: dict[str, list[float]] = field(default_factory=dict)
    explore: dict[str, Any] | None = None
    situations: dict[str, Any] | None = None  # situations.json (harness.interop.situations_file)


def _prim(p) -> dict:
    out = {"position": [round(float(x), 4) for x in p.position],
           "orientation": [round(float(x), 6) for x in p.orientation]}
    if hasattr(p, "size"):
        out.update(type="box", size=[round(float(x), 4) for x in p.size])
    else:
        out.update(type="cylinder", radius=round(float(p.radius), 4), height=round(float(p.height), 4))
    return out


def robot_json(robot) -> dict:
    """The robot's kinematic chain and spheres, for forward kinematics in the page."""
    c = robot.chain
    return {
        "name": robot.name, "parent": c.parent.tolist(), "placement": np.round(c.placement, 6).tolist(),
        "axis": np.round(c.axis, 6).tolist(), "sphere_joint": c.sphere_joint.tolist(),
        "sphere_offset": np.round(c.sphere_offset, 5).tolist(), "sphere_radius": np.round(c.sphere_radius, 5).tolist(),
    }


def subsample(trajectory: np.ndarray, n: int = MAX_WAYPOINTS) -> np.ndarray:
    traj = np.asarray(trajectory, dtype=float)
    if len(traj) <= n:
        return traj
    return traj[np.unique(np.round(np.linspace(0, len(traj) - 1, n)).astype(int))]


def _goals_by_situation(runs) -> dict[str, list[dict]]:
    """Every situation's straight-line runs to its goals, cheapest first (failed runs last)."""
    if runs is None or not len(runs):
        return {}
    out: dict[str, list[dict]] = {}
    for r in runs[["situation_id", "yaw_index", "yaw", "cost", "status"]].to_dict("records"):
        cost = float(r["cost"])
        out.setdefault(str(r["situation_id"]), []).append(
            {"yaw_index": int(r["yaw_index"]), "yaw": round(float(r["yaw"]), 4),
             "cost": None if not np.isfinite(cost) else cost, "status": str(r["status"])})
    for goals in out.values():
        goals.sort(key=lambda g: (g["cost"] is None, g["cost"] if g["cost"] is not None else 0.0))
    return out


def _first_choices(choices) -> dict[str, dict]:
    """A method's first choice row per situation id (one pass, not one filter per situation)."""
    out: dict[str, dict] = {}
    for r in choices.to_dict("records") if len(choices) else []:
        out.setdefault(str(r["situation_id"]), r)
    return out


def _float_or_none(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def collect_report_data(worlds_by_split: Mapping[str, Sequence[Any]], runs, experiments, store, robot,
                        suite, renders: Mapping[str, bytes] | None = None,
                        history_experiments: Sequence[Any] | None = None) -> ReportData:
    """Gather the chosen runs' cost histories and the explorable page's data (see the module doc).

    ``worlds_by_split``, ``runs`` and ``experiments`` are one replication's (the page shows
    replication 0; situation ids repeat across replications); the cost histories are those of the
    runs chosen in ``history_experiments`` (default ``experiments``: the pooled results, which the
    OMPL log lists). ``renders`` are the report's images: a ``fig7_<experiment>.png`` is shown
    beside the test situation it pictures (:func:`harness.report.pictures.representative_choice`).
    """
    from harness.report.pictures import best_method, representative_choice

    from harness.interop.situations_file import situations_payload

    goal_spec = suite.task.goal_set
    data = ReportData(situations=situations_payload(worlds_by_split, robot.name, goal_spec.yaw_samples,
                                                    goal_spec.grasp_height))
    keys: list[str] = []
    for exp in history_experiments if history_experiments is not None else experiments:
        for m in exp.methods:
            keys += [str(k) for k in m.choices.get("run_key", []) if isinstance(k, str) and k]
    for key in dict.fromkeys(keys):
        history = store.load_cost_history(key)
        if history is not None:
            data.cost_histories[key] = [float(x) for x in history]

    specs = {e.name: e for e in suite.experiments}
    goals = _goals_by_situation(runs)
    trajectories: dict[str, list] = {}
    page_experiments = []
    for exp in experiments:
        spec = specs.get(exp.name)
        if spec is None:
            continue
        rendered = None
        method = best_method(exp)
        choice = representative_choice(method.choices) if method is not None else None
        if choice is not None and f"fig7_{exp.name}.png" in (renders or {}):
            rendered = str(choice["situation_id"])
        situations = []
        firsts = [(m, _first_choices(m.choices)) for m in exp.methods]
        for w in worlds_by_split.get(spec.test, []):
            s = w.situation
            sid = s.situation_id
            chosen = []
            for m, first in firsts:
                r = first.get(sid)
                if r is None:
                    continue
                key = str(r["run_key"] or "")
                if key and key not in trajectories:
                    try:
                        traj = subsample(store.load_trajectory(key))
                        # a diverged run's trajectory may hold NaN: nothing to animate
                        trajectories[key] = np.round(traj, DIGITS).tolist() if np.isfinite(traj).all() else None
                    except Exception as exc:  # noqa: BLE001 - a missing trajectory only hides its animation
                        log.info("report: no trajectory for run %s (%s)", key[:12], exc)
                        trajectories[key] = None
                chosen.append({
                    "method": m.label, "yaw_index": int(r["chosen_yaw_index"]),
                    "loss": _float_or_none(r["loss_over_min_pct"]), "cost": _float_or_none(r["chosen_cost"]),
                    "status": str(r["status"]), "collision_free": bool(r["collision_free"]),
                    "excluded": bool(r["excluded"]), "run": key if trajectories.get(key) is not None else None,
                })
            situations.append({
                "id": sid, "start": [round(float(x), DIGITS) for x in s.start],
                "scene": {"table": _prim(s.table), "target": _prim(s.target),
                          "obstacles": [_prim(o) for o in s.obstacles]},
                "goals": goals.get(sid, []), "choices": chosen,
                "render": f"fig7_{exp.name}.png" if rendered == sid else None,
            })
        page_experiments.append({"name": exp.name, "situations": situations})
    data.explore = {"robot": robot_json(robot), "experiments": page_experiments,
                    "trajectories": {k: v for k, v in trajectories.items() if v is not None}}
    return data
