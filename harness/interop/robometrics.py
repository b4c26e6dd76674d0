"""The robometrics / cuRobo problem format: our situations out, and back in (issue 18 item 2).

The format, as read from its sources: fishbotics/robometrics ``robometrics/datasets.py``
(``structure_problems`` asserts the key sets below and builds geometrout cuboids/cylinders from
``dims``/``radius``/``height`` and ``pose[:3]``, ``pose[3:]``) and its
``robometrics/content/dataset/demo_set.yaml``; NVlabs/curobo ``benchmark/robometrics_benchmark.py``,
which loads the same files (``motion_benchmaker_raw``, ``mpinets_raw``, ``demo_raw``), skips every
problem whose ``collision_buffer_ik`` is negative, plans from ``start`` to ``goal_pose``
(``position_xyz + quaternion_wxyz``) and builds its world with ``WorldConfig.from_dict(obstacles)``.
A file is a YAML (or JSON) mapping from a problem-set name to a list of problems, each with
exactly the keys

    start                 (n,) joint configuration
    goal_pose             {frame, position_xyz: [x, y, z], quaternion_wxyz: [w, x, y, z]}
    goal_ik               [(n,) ...] joint configurations that reach the goal
    obstacles             {cuboid: {name: {dims: [x, y, z], pose: [x, y, z, qw, qx, qy, qz]}},
                           cylinder: {name: {radius, height, pose}}}
    collision_buffer_ik   float, metres (negative: an invalid problem)
    world_frame           the frame everything is expressed in (the robot's base link)

Mapping to ours (a problem set per split, a problem per situation, in index order):

* the table is the cuboid ``table``, the bottle the cylinder ``target``, clutter ``obstacle_<i>``
  (cuboid or cylinder, ``i`` its position in the situation); our cylinders stand along their local
  z axis, as geometrout's and cuRobo's do;
* ``goal_ik`` is our goal set: one configuration per kept grasp yaw (robometrics' goal_ik are IK
  solutions of one pose; ours reach the poses of the whole grasp region, so a planner that plans
  to any of them plans to the goal set);
* ``goal_pose`` is the grasp frame's pose at the first goal (the region is every yaw about the
  target's axis through that point), ``collision_buffer_ik`` 0 (our IK keeps only goals that are
  collision free with no margin).

On import, a problem's yaw index is recovered from each ``goal_ik`` configuration's approach
direction (``GraspRegion.yaw_of``) on ``yaw_samples`` samples; without ``goal_ik`` our IK builds
the goal set (``goal_set_for``) with the grasp height taken from ``goal_pose``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from harness.errors import BadInputError
from harness.interop.situations_file import FixedSituation

PROBLEM_KEYS = ("collision_buffer_ik", "goal_ik", "goal_pose", "obstacles", "start", "world_frame")
OBSTACLE_KINDS = ("cuboid", "cylinder")
GOAL_POSE_KEYS = ("frame", "position_xyz", "quaternion_wxyz")


def _pose(position, orientation_xyzw) -> list[float]:
    x, y, z, w = (float(v) for v in orientation_xyzw)
    return [*(float(v) for v in position), w, x, y, z]


def _split_pose(pose, where: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if len(pose) != 7:
        raise BadInputError(f"{where}: pose needs 7 values [x, y, z, qw, qx, qy, qz], got {len(pose)}")
    x, y, z, qw, qx, qy, qz = (float(v) for v in pose)
    return (x, y, z), (qx, qy, qz, qw)


def _primitive(p) -> tuple[str, dict]:
    from harness.world.scene import Box

    if isinstance(p, Box):
        return "cuboid", {"dims": [float(v) for v in p.size], "pose": _pose(p.position, p.orientation)}
    return "cylinder", {"radius": float(p.radius), "height": float(p.height), "pose": _pose(p.position, p.orientation)}


def base_frame(robot) -> str:
    """The robot's base link (the first frame after pinocchio's ``universe``)."""
    return str(robot.model.frames[1].name)


def problem_of(fixed: FixedSituation, robot) -> dict:
    """One robometrics problem for one situation and its goals."""
    s = fixed.situation
    obstacles: dict[str, dict] = {"cuboid": {}, "cylinder": {}}
    for name, prim in (("table", s.table), ("target", s.target),
                       *((f"obstacle_{i}", o) for i, o in enumerate(s.obstacles))):
        kind, entry = _primitive(prim)
        obstacles[kind][name] = entry
    if not fixed.goals:
        raise BadInputError(f"situation {s.situation_id} has no goal to export")
    R, p = robot.frame_pose(np.asarray(fixed.goals[0][2], dtype=float), robot.grasp_frame)
    from scipy.spatial.transform import Rotation

    qx, qy, qz, qw = Rotation.from_matrix(R).as_quat()
    return {
        "collision_buffer_ik": 0.0,
        "goal_ik": [[float(v) for v in q] for _, _, q in fixed.goals],
        "goal_pose": {"frame": robot.grasp_frame, "position_xyz": [float(v) for v in p],
                      "quaternion_wxyz": [float(qw), float(qx), float(qy), float(qz)]},
        "obstacles": obstacles,
        "start": [float(v) for v in s.start],
        "world_frame": base_frame(robot),
    }


def export_problems(splits: Mapping[str, Sequence[FixedSituation]], robot) -> dict[str, list[dict]]:
    """``{problem set (split) name: [problem, ...]}``, situations in index order."""
    return {split: [problem_of(f, robot) for f in sorted(items, key=lambda f: f.situation.index)]
            for split, items in splits.items()}


# ------------------------------------------------------------------------------------------------
# Import
# ------------------------------------------------------------------------------------------------
def check_problem(problem: Any, where: str) -> None:
    """Raise :class:`BadInputError` unless ``problem`` has the format's keys (module docstring)."""
    if not isinstance(problem, Mapping):
        raise BadInputError(f"{where}: a problem is a mapping, got {type(problem).__name__}")
    keys = set(problem)
    missing = [k for k in PROBLEM_KEYS if k not in keys and k != "goal_ik"]
    if missing:
        raise BadInputError(f"{where}: missing key(s) {', '.join(missing)}")
    extra = sorted(keys - set(PROBLEM_KEYS))
    if extra:
        raise BadInputError(f"{where}: unknown key(s) {', '.join(extra)}; the format has {', '.join(PROBLEM_KEYS)}")
    obstacles = problem["obstacles"]
    if not isinstance(obstacles, Mapping) or set(obstacles) - set(OBSTACLE_KINDS):
        raise BadInputError(f"{where}: obstacles must map {' and '.join(OBSTACLE_KINDS)} to named shapes, "
                            f"got {sorted(obstacles) if isinstance(obstacles, Mapping) else obstacles!r}")
    pose = problem["goal_pose"]
    if not isinstance(pose, Mapping) or set(pose) != set(GOAL_POSE_KEYS):
        raise BadInputError(f"{where}: goal_pose needs exactly {', '.join(GOAL_POSE_KEYS)}")


def _shapes(problem: Mapping, where: str) -> tuple[Any, Any, list]:
    from harness.world.scene import Box, Cylinder

    cuboids = dict(problem["obstacles"].get("cuboid") or {})
    cylinders = dict(problem["obstacles"].get("cylinder") or {})
    if "table" not in cuboids:
        raise BadInputError(f"{where}: no cuboid named 'table' (the surface the target stands on)")
    if "target" not in cylinders:
        raise BadInputError(f"{where}: no cylinder named 'target': our task grasps a bottle from the side")
    shapes = []
    for kind, entries in (("cuboid", cuboids), ("cylinder", cylinders)):
        for name, d in entries.items():
            at = f"{where}: obstacles.{kind}.{name}"
            try:
                pos, quat = _split_pose(d["pose"], at)
                shape = (Box(tuple(float(v) for v in d["dims"]), pos, quat) if kind == "cuboid"
                         else Cylinder(float(d["radius"]), float(d["height"]), pos, quat))
            except (KeyError, TypeError, ValueError) as exc:
                raise BadInputError(f"{at}: {type(exc).__name__}: {exc}") from None
            shapes.append((name, shape))
    named = dict(shapes)

    def order(item):  # obstacle_<i> in its place, any other name after them in file order
        m = re.fullmatch(r"obstacle_(\d+)", item[1][0])
        return (0, int(m.group(1))) if m else (1, item[0])

    clutter = [shape for _, (name, shape) in sorted(enumerate(shapes), key=order)
               if name not in ("table", "target")]
    return named["table"], named["target"], clutter


def situations_from_problems(doc: Mapping[str, Sequence[Mapping]], robot, yaw_samples: int = 16,
                             ik_restarts: int = 6, source: str = "<file>"
                             ) -> tuple[dict[str, list[FixedSituation]], float, list[str]]:
    """Our situations and goal sets from a robometrics document.

    Returns ``({split: [FixedSituation]}, grasp_height, notes)``. Problems with a negative
    ``collision_buffer_ik`` are skipped (cuRobo's benchmark does the same) and named in ``notes``.
    """
    from harness.suite import GoalSetSpec
    from harness.world.goalset import grasp_region_for, yaw_samples as yaws_of
    from harness.world.situations import Situation
    from harness.worlds import goal_set_for

    if not isinstance(doc, Mapping) or not doc:
        raise BadInputError(f"{source}: a robometrics file maps problem-set names to lists of problems")
    yaws = yaws_of(yaw_samples)
    out: dict[str, list[FixedSituation]] = {}
    notes: list[str] = []
    heights: list[float] = []
    for split, problems in doc.items():
        if not isinstance(problems, Sequence) or isinstance(problems, (str, bytes)):
            raise BadInputError(f"{source}: {split}: a problem set is a list of problems")
        out[str(split)] = []
        for i, problem in enumerate(problems):
            where = f"{source}: {split}[{i}]"
            check_problem(problem, where)
            if float(problem["collision_buffer_ik"]) < 0:
                notes.append(f"{split}[{i}]: collision_buffer_ik < 0 marks an invalid problem; skipped")
                continue
            if problem["world_frame"] != base_frame(robot):
                raise BadInputError(f"{where}: world_frame {problem['world_frame']!r} is not the base of "
                                    f"{robot.name} ({base_frame(robot)!r})")
            table, target, clutter = _shapes(problem, where)
            start = tuple(float(v) for v in problem["start"])
            if len(start) != robot.n_dof:
                raise BadInputError(f"{where}: start has {len(start)} values, {robot.name} has {robot.n_dof} joints")
            situation = Situation(split=str(split), index=len(out[str(split)]), robot=robot.name, start=start,
                                  table=table, target=target, obstacles=tuple(clutter))
            height = 0.0
            pose = problem["goal_pose"]
            if pose["frame"] == robot.grasp_frame:
                from scipy.spatial.transform import Rotation

                axis = Rotation.from_quat(target.orientation).as_matrix()[:, 2]
                offset = np.asarray(pose["position_xyz"], dtype=float) - np.asarray(target.position)
                height = round(float(offset @ axis), 6)  # the IK's residual is far below a micrometre
            heights.append(height)
            goal_ik = problem.get("goal_ik") or []
            if goal_ik:
                region = grasp_region_for(situation, height, robot)
                goals = {}
                for q in goal_ik:
                    q = np.asarray(q, dtype=float)
                    if q.shape != (robot.n_dof,):
                        raise BadInputError(f"{where}: a goal_ik entry has {q.size} values, expected {robot.n_dof}")
                    k = int(np.round(region.yaw_of(robot, q) / (2 * np.pi / yaw_samples))) % yaw_samples
                    goals.setdefault(k, q)  # two IK solutions of one yaw: the first is the goal
                fixed = [(k, float(yaws[k]), goals[k]) for k in sorted(goals)]
            else:
                spec = GoalSetSpec(yaw_samples=yaw_samples, grasp_height=height, ik_restarts=ik_restarts,
                                   min_goals=1)
                gs = goal_set_for(situation, robot, spec)
                fixed = [(g.yaw_index, float(g.yaw), np.asarray(g.q, dtype=float)) for g in gs.goals]
            out[str(split)].append(FixedSituation(situation, fixed))
    distinct = sorted(set(heights))
    if len(distinct) > 1:
        notes.append(f"grasp heights differ between problems ({distinct}); the file records the first")
    return out, (distinct[0] if distinct else 0.0), notes


def load_problems(path: str | Path) -> dict:
    """A robometrics file (YAML or JSON) as a dict; a clear error naming the file otherwise."""
    import yaml

    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text("utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise BadInputError(f"{path}: cannot read a robometrics file: {exc}") from None
    if not isinstance(doc, dict):
        raise BadInputError(f"{path}: a robometrics file maps problem-set names to lists of problems")
    return doc
