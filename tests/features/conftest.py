import pytest

from harness.world.robot import load_robot


@pytest.fixture(scope="session")
def panda():
    return load_robot("panda")
