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


@pytest.mark.parametrize("link", load_robot("panda").collision_links)
def test_panda_sphere_coverage(link):
    robot = load_robot("panda")
    cov = coverage(robot, link)
    print(f"{link}: {100 * cov:.2f} % of surface samples within {TOL * 100:.0f} cm of the spheres")
    assert cov >= 0.99


def test_sphere_count_modest():
    assert 40 <= len(load_robot("panda").sphere_radius) <= 64
