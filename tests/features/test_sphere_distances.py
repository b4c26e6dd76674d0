"""The fused kinematics + SDF kernel against the plain references (pinocchio, Scene.signed_distance)."""

import numpy as np
import pytest

from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene
from harness_plugins.features.sphere_distances import sphere_centers_batch, sphere_distances


def _quat_z(angle):
    return (0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2))


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def configurations(panda):
    return np.random.default_rng(3).uniform(panda.lower, panda.upper, size=(40, panda.n_dof))


def test_batched_kinematics_matches_pinocchio(panda, configurations):
    reference = np.stack([panda.sphere_centers(q) for q in configurations])
    np.testing.assert_allclose(sphere_centers_batch(panda.chain, configurations), reference, atol=1e-12)


def test_kernel_matches_the_references(panda, configurations):
    scene = Scene(
        table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
        target=Cylinder(radius=0.03, height=0.2, position=(0.55, 0.0, 0.3)),
        obstacles=(
            Box(size=(0.06, 0.1, 0.3), position=(0.5, 0.25, 0.35), orientation=_quat_z(0.4)),
            Cylinder(radius=0.04, height=0.25, position=(0.45, -0.2, 0.33),
                     orientation=(np.sin(0.2), 0.0, 0.0, np.cos(0.2))),
        ),
    )
    reference = np.stack([panda.sphere_centers(q) for q in configurations])
    for include_target in (True, False):
        centres, sdf = sphere_distances(panda.chain, scene.arrays(include_target), configurations)
        np.testing.assert_allclose(centres, reference, atol=1e-12)
        expected = scene.signed_distance(reference.reshape(-1, 3), include_target).reshape(sdf.shape)
        np.testing.assert_allclose(sdf, expected, atol=1e-12)


def test_target_distance_matches_the_reference(panda, configurations):
    # the third array with target=: the signed distance to the bottle alone, what the minimal
    # features' target clearance is (harness.world.scene.cylinder_sdf, the numpy reference)
    from harness.world.scene import cylinder_sdf

    target = Cylinder(radius=0.03, height=0.2, position=(0.55, 0.0, 0.3), orientation=(np.sin(0.1), 0.0, 0.0, np.cos(0.1)))
    scene = Scene(table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)), target=target, obstacles=())
    centres, sdf, target_sdf = sphere_distances(panda.chain, scene.arrays(False), configurations, target=target)
    plain_centres, plain_sdf = sphere_distances(panda.chain, scene.arrays(False), configurations)
    assert np.array_equal(centres, plain_centres) and np.array_equal(sdf, plain_sdf)
    expected = cylinder_sdf(target.rotation[None], np.asarray(target.position, dtype=float)[None],
                            np.array([target.radius]), np.array([0.5 * target.height]), centres.reshape(-1, 3),
                            gradient=False)[0].reshape(target_sdf.shape)
    np.testing.assert_allclose(target_sdf, expected, atol=1e-12)
    # close enough to matter: some spheres of these configurations are within 5 cm of the bottle
    assert (target_sdf < 0.05).any()
