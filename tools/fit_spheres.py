"""Fit the collision-sphere model of a robot and its self-collision ignore pairs.

    python tools/fit_spheres.py panda          # rewrites harness/world/robots/panda.yaml

Per link (geometry = convex hull of the URDF collision mesh, harness.world.meshes):
sample the hull surface, draw candidate centres inside the hull, give each candidate the radius of
its inscribed sphere plus a protrusion, and pick candidates greedily (set cover) by how many still
uncovered surface points they bring within ``TOL`` of the union, until ``TARGET`` coverage or the
link's ``sphere_budget`` is reached; the smallest protrusion that reaches ``REQUIRED`` is kept. The coverage test (tests/world/test_spheres.py) re-checks the
result with fresh samples.

Self-collision ignore pairs follow the MoveIt setup-assistant rules on the same hulls (python-fcl):
links adjacent in the kinematic tree, pairs in contact at the nominal configuration, and pairs in
contact in more than ``ALWAYS`` of random configurations.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.world.meshes import LinkHull, link_hulls, pybullet_data_path
from harness.world.robot import ROBOTS_DIR, Robot

TOL = 0.01          # coverage tolerance, m (the criterion)
TARGET = 0.999      # stop adding spheres once this fraction of samples is covered
REQUIRED = 0.995    # accept a protrusion level once the cover reaches this (test threshold: 0.99)
PROTRUSIONS = (0.0, 0.0025, 0.005, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04)
N_SURFACE = 5000
N_CANDIDATES = 5000
N_RANDOM_CONFIGS = 2000
ALWAYS = 0.95


def _greedy(covers: np.ndarray, budget: int) -> tuple[list[int], float]:
    covered = np.zeros(covers.shape[1], dtype=bool)
    chosen: list[int] = []
    while len(chosen) < budget and covered.mean() < TARGET:
        gain = (covers & ~covered).sum(axis=1)
        best = int(np.argmax(gain))
        if gain[best] == 0:
            break
        chosen.append(best)
        covered |= covers[best]
    return chosen, float(covered.mean())


def fit_link(hull: LinkHull, budget: int, rng: np.random.Generator) -> tuple[np.ndarray, float, float]:
    """Sphere fit of one hull: (k,4) rows [x, y, z, r], coverage, and the protrusion used.

    Candidates are inscribed spheres grown by a protrusion ``P`` past the hull; the smallest
    ``P`` of ``PROTRUSIONS`` for which the greedy cover reaches ``REQUIRED`` within the budget wins,
    so spheres stick out of the link no more than its shape and the budget force them to.
    """
    surface = hull.surface_samples(N_SURFACE, rng)
    lo, hi = hull.vertices.min(0), hull.vertices.max(0)
    cand = []
    while sum(len(c) for c in cand) < N_CANDIDATES:
        x = lo + (hi - lo) * rng.random((4 * N_CANDIDATES, 3))
        cand.append(x[hull.inside_depth(x) > 1e-3])
    cand = np.vstack(cand)[:N_CANDIDATES]
    depth = hull.inside_depth(cand)
    dist = np.empty((len(cand), len(surface)), dtype=np.float32)
    for i in range(0, len(cand), 500):
        dist[i:i + 500] = np.linalg.norm(surface[None, :, :] - cand[i:i + 500, None, :], axis=2)
    best = None
    for P in PROTRUSIONS:
        radius = depth + P
        chosen, cov = _greedy(dist <= (radius[:, None] + TOL), budget)
        best = (np.column_stack([cand[chosen], radius[chosen]]), cov, P)
        if cov >= REQUIRED:
            break
    return best


def ignore_pairs(robot: Robot, rng: np.random.Generator) -> list[list[str]]:
    from harness.world.collision import CollisionChecker
    from harness.world.scene import Box, Cylinder, Scene

    links = list(robot.collision_links)
    far = Scene(Box((0.1, 0.1, 0.1), (50.0, 0.0, 0.0)), Cylinder(0.1, 0.1, (-50.0, 0.0, 0.0)))
    checker = CollisionChecker(robot, far, self_pairs=list(itertools.combinations(links, 2)))
    pairs = set()
    # adjacent: the two links' frames hang off the same joint or off a parent/child joint pair
    joint_of = {l: robot.model.frames[robot.model.getFrameId(l)].parentJoint for l in links}
    for a, b in itertools.combinations(links, 2):
        ja, jb = joint_of[a], joint_of[b]
        if ja == jb or robot.model.parents[ja] == jb or robot.model.parents[jb] == ja:
            pairs.add(tuple(sorted((a, b))))
    for a, b in checker.self_collisions(robot.nominal):
        pairs.add(tuple(sorted((a, b))))
    counts: dict[tuple[str, str], int] = {}
    for _ in range(N_RANDOM_CONFIGS):
        q = robot.lower + (robot.upper - robot.lower) * rng.random(robot.n_dof)
        for a, b in checker.self_collisions(q):
            key = tuple(sorted((a, b)))
            counts[key] = counts.get(key, 0) + 1
    for key, c in counts.items():
        if c > ALWAYS * N_RANDOM_CONFIGS:
            pairs.add(key)
    return [list(p) for p in sorted(pairs)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    path = ROBOTS_DIR / f"{args.robot}.yaml"
    spec = yaml.safe_load(path.read_text())
    hulls = link_hulls(str(pybullet_data_path() / spec["urdf"]))
    rng = np.random.default_rng(args.seed)
    spheres = {}
    for link in spec["collision_links"]:
        rows, cov, prot = fit_link(hulls[link], int(spec["sphere_budget"][link]), rng)
        spheres[link] = [[round(float(x), 4) for x in r] for r in rows]
        print(f"{link:24s} {len(rows):2d} spheres  coverage {100 * cov:6.2f} %  protrusion {1000 * prot:.1f} mm")
    spec["spheres"] = spheres
    # the elbow sphere: the one of the elbow link closest to that link's frame origin (the joint)
    elbow_link = spec["elbow_sphere"]["link"]
    c = np.array(spheres[elbow_link])[:, :3]
    spec["elbow_sphere"] = {"link": elbow_link, "index": int(np.argmin(np.linalg.norm(c, axis=1)))}
    spec["self_collision_ignore"] = []
    robot = Robot(spec, source=str(path))
    spec["self_collision_ignore"] = ignore_pairs(robot, rng)
    print(f"total {sum(len(v) for v in spheres.values())} spheres, "
          f"{len(spec['self_collision_ignore'])} self-collision ignore pairs")
    header = (f"# Robot data file. `spheres`, `elbow_sphere.index` and `self_collision_ignore` are generated by\n"
              f"# `python tools/fit_spheres.py {args.robot}` (seed {args.seed}); edit the rest by hand.\n"
              f"# spheres: per link, rows [x, y, z, radius] in the link frame, metres.\n")
    path.write_text(header + yaml.safe_dump(spec, sort_keys=False, default_flow_style=None, width=110))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
