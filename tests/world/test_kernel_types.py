"""The SDF helpers of harness.world.kernels (``box_distance``, ``cylinder_sdf``) are compiled
functions of their own, one machine-code specialisation per numba type of the scene arrays they
are given. Their three callers -- the collision check's compiled broad phase (harness.world.cull,
arrays from harness.world.collision), the optimizer's obstacle kernel (chomp_kernel) and the
features' sphere distances -- hand them the same types (C-contiguous, read-only float64), so an
empty cache compiles each helper once, not once per flavour (issue 19 item 4)."""

import numba
import numpy as np
import pytest

from harness.world.collision import CollisionChecker
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

SCENE = Scene(Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1)), Cylinder(0.03, 0.2, (0.45, 0.0, 0.3)),
              (Box((0.06, 0.08, 0.25), (0.45, 0.3, 0.325)), Cylinder(0.04, 0.3, (0.62, -0.2, 0.35))))
FIELDS = ("box_rotation", "box_position", "box_half", "cyl_rotation", "cyl_position", "cyl_radius", "cyl_half_height")


def _expected(arrays) -> dict:
    return {f: numba.types.Array(numba.float64, np.ndim(getattr(arrays, f)), "C", readonly=True) for f in FIELDS}


def _by_value(args, arrays) -> dict:
    """The numba type of the argument holding each scene field (found by its values)."""
    out = {}
    for f in FIELDS:
        want = np.asarray(getattr(arrays, f), dtype=float)
        hits = [a for a in args if isinstance(a, np.ndarray) and a.shape == want.shape and np.array_equal(a, want)]
        assert hits, f
        out[f] = numba.typeof(hits[0])
    return out


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


def test_collision_check_passes_read_only_scene_arrays(robot):
    k = CollisionChecker(robot, SCENE)._k_scene
    got = dict(zip(FIELDS, map(numba.typeof, (k[0], k[1], k[2], k[4], k[5], k[6], k[7]))))
    assert got == _expected(SCENE.arrays())


def test_obstacle_kernel_passes_the_same_types(robot):
    from harness_plugins.optimizers.chomp_kernel import kernel_arguments

    for include_target in (True, False):
        arrays = SCENE.arrays(include_target)
        assert _by_value(kernel_arguments(robot, SCENE, 0.1, include_target), arrays) == _expected(arrays)


def test_sphere_distances_passes_the_same_types(robot, monkeypatch):
    from harness_plugins.features import sphere_distances as sd

    seen = []
    monkeypatch.setattr(sd, "_kernel", lambda *args: seen.append(args))
    arrays = SCENE.arrays(include_target=False)
    sd.sphere_distances(robot.chain, arrays, np.atleast_2d(robot.nominal))
    assert _by_value(seen[0][6:13], arrays) == _expected(arrays)


def test_a_writable_array_is_another_type():
    a = np.zeros((2, 3))
    b = a.copy()
    b.setflags(write=False)
    assert numba.typeof(a) != numba.typeof(b)
