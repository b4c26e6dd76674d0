import pytest

from harness.world.scene import Box, Cylinder, Scene


@pytest.fixture(scope="session")
def cluttered_scene():
    """The benchmarks' common scene: the default table, a bottle and three obstacles (16 yaw samples
    keep 9–10 goals for the Panda's nominal start)."""
    return Scene(
        table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
        target=Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3)),
        obstacles=(Box(size=(0.06, 0.08, 0.25), position=(0.45, 0.3, 0.325)),
                   Cylinder(radius=0.04, height=0.3, position=(0.62, -0.2, 0.35)),
                   Box(size=(0.1, 0.05, 0.15), position=(0.3, -0.28, 0.275))),
    )
