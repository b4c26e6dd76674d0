"""The collision-sphere model covers every link's collision geometry (convex hull of its mesh)."""

import numpy as np
import pytest

from harness.world.meshes import link_hulls
from harness.world.robot import load_robot

TOL = 0.01


def coverage(robot, link, n=4000, seed=7):
    hull = link_hulls(robot.urdf_path)[link]
    pts = hull.surface_samples(n, np.random.default_rng(seed))
    mask = np.array(robot.sphere_link) == link
    c, r = robot.sphere_center_local[mask], robot.sphere_radius[mask]
    gap = (np.linalg.norm(pts[:, None, :] - c[None], axis=2) - r).min(axis=1)
    return float(np.mean(gap <= TOL))


CASES = [(name, link) for name in ("panda", "iiwa") for link in load_robot(name).collision_links]


@pytest.mark.parametrize("name, link", CASES)
def test_sphere_coverage(name, link):
    robot = load_robot(name)
    cov = coverage(robot, link)
    print(f"{name} {link}: {100 * cov:.2f} % of surface samples within {TOL * 100:.0f} cm of the spheres")
    assert cov >= 0.99


@pytest.mark.parametrize("name", ["panda", "iiwa"])
def test_sphere_count_modest(name):
    assert 40 <= len(load_robot(name).sphere_radius) <= 64
