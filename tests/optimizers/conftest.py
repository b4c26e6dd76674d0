"""Shared fixtures of the optimizer tests: the Panda, a cluttered table-top scene, test trajectories."""

import numpy as np
import pytest

from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

# The suite's default table (harness.suite.TableSpec) and bottle, with clutter of every primitive
# kind, rotated, close enough to the arm's workspace that trajectories pass through it.
TABLE = Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1))
BOTTLE = Cylinder(0.03, 0.2, (0.55, 0.05, 0.3))


def _quat_z(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(angle / 2)), float(np.cos(angle / 2)))


@pytest.fixture(scope="session")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="session")
def clutter() -> Scene:
    return Scene(
        table=TABLE,
        target=BOTTLE,
        obstacles=(
            Box((0.08, 0.2, 0.3), (0.5, -0.2, 0.35), _quat_z(0.6)),
            Cylinder(0.04, 0.25, (0.45, 0.3, 0.325)),
            Box((0.3, 0.1, 0.1), (0.45, 0.0, 0.75), (0.2, 0.1, 0.3, 0.927)),
            Cylinder(0.05, 0.3, (0.3, -0.35, 0.5), (0.38, 0.0, 0.0, 0.925)),
        ),
    )


@pytest.fixture(scope="session")
def random_trajectories():
    return _random_trajectories


def _random_trajectories(robot, n_trajectories: int, n_waypoints: int, seed: int) -> list[np.ndarray]:
    """Smooth random trajectories through the arm's front workspace (start and goal near the
    nominal configuration, plus a random bump), which cross the clutter above."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n_waypoints)[:, None]
    out = []
    for _ in range(n_trajectories):
        a = robot.nominal + rng.uniform(-0.8, 0.8, robot.n_dof)
        b = robot.nominal + rng.uniform(-0.8, 0.8, robot.n_dof)
        bump = np.sin(np.pi * s * rng.integers(1, 4)) * rng.normal(0.0, 0.4, robot.n_dof)
        out.append(np.clip((1 - s) * a + s * b + bump, robot.lower, robot.upper))
    return out
