"""Where on the table the whole ring of side grasps is reachable: the geometry behind the suites' target ranges.

For a grid of bottle positions on an empty table (no clutter), solve the goal set exactly as a run
does (:func:`harness.world.goalset.build_goal_set`, the nominal start as the first IK seed) and
print the share of the yaw samples that keep a collision-free goal, with the drop reasons. The
shipped suites take their target ranges from the region this map shows at or above 75 % (issue 14:
"rings of goals"), never from a leaderboard.

    python tools/reachability_map.py                       # Panda, default table, 16 yaws
    python tools/reachability_map.py --x 0.3 0.6 7 --y -0.3 0.3 7 --json out.json
"""

from __future__ import annotations

import argparse
import collections
import json
import sys

import numpy as np

from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene


def reachable_share(robot, x: float, y: float, table: Box, radius: float, height: float, n_yaw: int,
                    grasp_height: float, restarts: int) -> tuple[float, collections.Counter]:
    """Share of the ``n_yaw`` grasps of a bottle at (x, y) with a collision-free goal, and why the
    others were dropped."""
    z_top = table.position[2] + table.size[2] / 2.0
    scene = Scene(table, Cylinder(radius, height, (x, y, z_top + height / 2.0)), ())
    gs = build_goal_set(robot, scene, robot.nominal, n_yaw=n_yaw, grasp_height=grasp_height,
                        ik_restarts=restarts, seed=0)
    return len(gs.goals) / n_yaw, collections.Counter(gs.dropped.values())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--x", nargs=3, type=float, default=[0.35, 0.65, 7], metavar=("LO", "HI", "N"))
    ap.add_argument("--y", nargs=3, type=float, default=[-0.3, 0.3, 7], metavar=("LO", "HI", "N"))
    ap.add_argument("--table-size", nargs=3, type=float, default=[0.8, 1.2, 0.2])
    ap.add_argument("--table-position", nargs=3, type=float, default=[0.75, 0.0, 0.1])
    ap.add_argument("--radius", type=float, default=0.03)
    ap.add_argument("--height", type=float, default=0.2)
    ap.add_argument("--yaw-samples", type=int, default=16)
    ap.add_argument("--grasp-height", type=float, default=0.0)
    ap.add_argument("--ik-restarts", type=int, default=6)
    ap.add_argument("--json", help="also write the map as JSON here")
    args = ap.parse_args(argv)
    robot = load_robot(args.robot)
    table = Box(tuple(args.table_size), tuple(args.table_position))
    xs = np.linspace(args.x[0], args.x[1], int(args.x[2]))
    ys = np.linspace(args.y[0], args.y[1], int(args.y[2]))
    rows = []
    reasons: collections.Counter = collections.Counter()
    print("reachable share of the yaw samples (rows: x, columns: y)")
    print("x \\ y  " + " ".join(f"{y:6.2f}" for y in ys))
    for x in xs:
        line = []
        for y in ys:
            share, why = reachable_share(robot, float(x), float(y), table, args.radius, args.height,
                                         args.yaw_samples, args.grasp_height, args.ik_restarts)
            reasons.update(why)
            rows.append({"x": float(x), "y": float(y), "share": share, "dropped": dict(why)})
            line.append(f"{share:6.2f}")
        print(f"{x:5.2f}  " + " ".join(line), flush=True)
    print("drop reasons over the grid:", dict(reasons))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"args": vars(args), "grid": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
