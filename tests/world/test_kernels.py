"""The shared numba kernels held to the readable references: scene.py's SDFs and pinocchio's FK."""

import numpy as np
import pytest
from numba import njit
from scipy.spatial.transform import Rotation

from harness.world.kernels import box_sdf, cylinder_sdf, forward_kinematics, frame_pose, sphere_center
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene
from harness.world.scene import box_sdf as box_sdf_reference
from harness.world.scene import cylinder_sdf as cylinder_sdf_reference


@njit(cache=False)
def _all_primitives(R, c, half, cR, cc, cr, chh, points, out_box, out_cyl):
    for i in range(points.shape[0]):
        p0, p1, p2 = points[i, 0], points[i, 1], points[i, 2]
        for b in range(half.shape[0]):
            out_box[b, i, 0], out_box[b, i, 1], out_box[b, i, 2], out_box[b, i, 3] = box_sdf(R, c, half, b, p0, p1, p2)
        for b in range(cr.shape[0]):
            out_cyl[b, i, 0], out_cyl[b, i, 1], out_cyl[b, i, 2], out_cyl[b, i, 3] = cylinder_sdf(
                cR, cc, cr, chh, b, p0, p1, p2)


@njit(cache=False)
def _sphere_centres(q, parent, placement, axis, sphere_joint, sphere_offset, centres, origins):
    n = q.shape[1]
    Rw = np.empty((n, 3, 3))
    zw = np.empty((q.shape[0], n, 3))
    for t in range(q.shape[0]):
        forward_kinematics(q[t], parent, placement, axis, Rw, origins, zw, t)
        for s in range(sphere_joint.shape[0]):
            centres[t, s, 0], centres[t, s, 1], centres[t, s, 2] = sphere_center(
                Rw, origins, t, sphere_joint[s], sphere_offset, s)


def _scene():
    rng = np.random.default_rng(7)
    tilted = tuple(Rotation.from_rotvec(rng.normal(size=3)).as_quat())
    return Scene(
        table=Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1)),
        target=Cylinder(0.03, 0.2, (0.55, 0.05, 0.3)),
        obstacles=(Box((0.06, 0.1, 0.2), (0.6, -0.2, 0.3), tilted),
                   Cylinder(0.04, 0.25, (0.45, 0.25, 0.33), tilted),
                   Box((0.1, 0.1, 0.1), (0.3, 0.3, 0.3))),  # a cube: ties between faces at its centre
    )


def _points(scene):
    rng = np.random.default_rng(8)
    centres = np.array([p.position for p in scene.primitives])
    near = centres[rng.integers(len(centres), size=600)] + rng.normal(scale=0.05, size=(600, 3))
    far = rng.uniform([0.0, -0.6, -0.1], [1.3, 0.6, 0.8], size=(200, 3))
    # the awkward points: centres (box face ties, the cylinders' axes) and points on the axes
    on_axis = np.array([scene.target.position]) + np.array([[0.0, 0.0, z] for z in (-0.2, -0.05, 0.0, 0.07, 0.3)])
    return np.ascontiguousarray(np.concatenate([near, far, centres, on_axis]))


def test_primitive_sdfs_and_gradients_match_scene_py():
    scene = _scene()
    arr = scene.arrays()
    points = _points(scene)
    out_box = np.empty((len(arr.box_half), len(points), 4))
    out_cyl = np.empty((len(arr.cyl_radius), len(points), 4))
    _all_primitives(arr.box_rotation, arr.box_position, arr.box_half, arr.cyl_rotation, arr.cyl_position,
                    arr.cyl_radius, arr.cyl_half_height, points, out_box, out_cyl)
    d, g = box_sdf_reference(arr.box_rotation, arr.box_position, arr.box_half, points)
    np.testing.assert_allclose(out_box[..., 0], d, atol=1e-12)
    np.testing.assert_allclose(out_box[..., 1:], g, atol=1e-12)
    d, g = cylinder_sdf_reference(arr.cyl_rotation, arr.cyl_position, arr.cyl_radius, arr.cyl_half_height, points)
    np.testing.assert_allclose(out_cyl[..., 0], d, atol=1e-12)
    np.testing.assert_allclose(out_cyl[..., 1:], g, atol=1e-12)
    assert (out_box[..., 0] < 0).any() and (out_cyl[..., 0] < 0).any(), "the points must reach inside"


@pytest.mark.parametrize("name", ["panda", "iiwa"])
def test_forward_kinematics_matches_pinocchio(name):
    robot = load_robot(name)
    chain = robot.chain
    q = np.random.default_rng(9).uniform(robot.lower, robot.upper, size=(25, robot.n_dof))
    centres = np.empty((len(q), len(chain.sphere_radius), 3))
    origins = np.empty((len(q), robot.n_dof, 3))
    _sphere_centres(q, chain.parent.astype(np.int64), np.ascontiguousarray(chain.placement, dtype=float),
                    np.ascontiguousarray(chain.axis, dtype=float), chain.sphere_joint.astype(np.int64),
                    np.ascontiguousarray(chain.sphere_offset, dtype=float), centres, origins)
    reference = np.stack([robot.sphere_centers(x) for x in q])
    np.testing.assert_allclose(centres, reference, atol=1e-12)


@njit(cache=False)
def _grasp_poses(q, parent, placement, axis, joint, frame_placement, R, p):
    n = q.shape[1]
    Rw = np.empty((n, 3, 3))
    ow = np.empty((1, n, 3))
    zw = np.empty((1, n, 3))
    for t in range(q.shape[0]):
        forward_kinematics(q[t], parent, placement, axis, Rw, ow, zw, 0)
        frame_pose(Rw, ow, 0, joint, frame_placement, R[t], p[t])


@pytest.mark.parametrize("name", ["panda", "iiwa"])
def test_frame_pose_matches_pinocchio(name):
    """The grasp frame's world pose from the chain (the optimizer's residual and the IK use it)."""
    robot = load_robot(name)
    chain = robot.chain
    q = np.random.default_rng(11).uniform(robot.lower, robot.upper, size=(25, robot.n_dof))
    R, p = np.empty((len(q), 3, 3)), np.empty((len(q), 3))
    _grasp_poses(q, chain.parent.astype(np.int64), np.ascontiguousarray(chain.placement, dtype=float),
                 np.ascontiguousarray(chain.axis, dtype=float), chain.grasp_joint, chain.grasp_placement, R, p)
    for t, x in enumerate(q):
        R_ref, p_ref = robot.frame_pose(x)
        np.testing.assert_allclose(R[t], R_ref, atol=1e-12)
        np.testing.assert_allclose(p[t], p_ref, atol=1e-12)


def test_forward_kinematics_general_axes():
    """Tilted joint axes take the Rodrigues branch (the shipped arms all turn about their local z)."""
    rng = np.random.default_rng(10)
    n = 5
    parent = np.array([-1, 0, 1, 1, 3], dtype=np.int64)  # a branch: joints 2 and 3 share a parent
    placement = np.zeros((n, 3, 4))
    for k in range(n):
        placement[k, :, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        placement[k, :, 3] = rng.normal(scale=0.2, size=3)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    axis[1] = (0.0, 0.0, -1.0)  # and one about -z, the fast path with a sign
    sphere_joint = np.array([-1, 0, 1, 2, 3, 4, 4], dtype=np.int64)
    sphere_offset = rng.normal(scale=0.1, size=(len(sphere_joint), 3))
    q = rng.uniform(-3, 3, size=(10, n))
    centres = np.empty((len(q), len(sphere_joint), 3))
    origins = np.empty((len(q), n, 3))
    _sphere_centres(q, parent, placement, axis, sphere_joint, sphere_offset, centres, origins)
    for t, qt in enumerate(q):
        R, p = [None] * n, [None] * n
        for k in range(n):
            Rp, pp = (np.eye(3), np.zeros(3)) if parent[k] < 0 else (R[parent[k]], p[parent[k]])
            R[k] = Rp @ placement[k, :, :3] @ Rotation.from_rotvec(axis[k] * qt[k]).as_matrix()
            p[k] = pp + Rp @ placement[k, :, 3]
        expected = [sphere_offset[s] if j < 0 else R[j] @ sphere_offset[s] + p[j] for s, j in enumerate(sphere_joint)]
        np.testing.assert_allclose(centres[t], expected, atol=1e-12)
        np.testing.assert_allclose(origins[t], p, atol=1e-12)


def test_sincos_gives_the_values_of_np_sin_and_np_cos():
    """kernels.sincos (one libm sincos call on Linux) must not change a bit of the kinematics."""
    from harness.world.kernels import sincos

    @njit
    def both(x, s, c):
        for i in range(x.shape[0]):
            s[i], c[i] = sincos(x[i])

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-7.0, 7.0, 200_000), rng.uniform(-1e-6, 1e-6, 10_000),
                        rng.uniform(-1e6, 1e6, 10_000), np.linspace(-np.pi, np.pi, 10_001),
                        [0.0, -0.0, np.pi / 2, 1e300, -1e300, 5e-324, np.inf, -np.inf, np.nan]])
    s, c = np.empty_like(x), np.empty_like(x)
    both(x, s, c)
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(s.view(np.int64), np.sin(x).view(np.int64))
        np.testing.assert_array_equal(c.view(np.int64), np.cos(x).view(np.int64))
