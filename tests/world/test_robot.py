"""Panda kinematics (pinocchio) against pybullet, Jacobians against finite differences."""

import numpy as np
import pybullet as p
import pytest
from scipy.spatial.transform import Rotation

from harness.errors import BadInputError
from harness.world.robot import available_robots, load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


@pytest.fixture(scope="module", params=["panda", "iiwa"])
def any_robot(request):
    return load_robot(request.param)


@pytest.fixture(scope="module")
def bullet(any_robot):
    cid = p.connect(p.DIRECT)
    body = p.loadURDF(any_robot.urdf_path, useFixedBase=True, physicsClientId=cid)
    yield any_robot, cid, body
    p.disconnect(cid)


def test_panda_model(robot):
    assert robot.n_dof == 7
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert np.all(robot.lower < robot.upper)
    assert np.all((robot.nominal >= robot.lower) & (robot.nominal <= robot.upper))
    assert len(robot.sphere_radius) >= 40
    assert robot.sphere_link[robot.elbow_sphere] == "panda_link4"
    assert {"panda", "iiwa"} <= set(available_robots())
    assert load_robot("panda") is robot  # cached per process


def test_unknown_robot_lists_known():
    with pytest.raises(BadInputError, match="panda"):
        load_robot("no_such_arm")


def test_fk_matches_pybullet_every_link(bullet):
    robot, cid, body = bullet
    index = {p.getJointInfo(body, j, physicsClientId=cid)[12].decode(): j
             for j in range(p.getNumJoints(body, physicsClientId=cid))}
    names = {p.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j for j in index.values()}
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(robot.lower, robot.upper)
        for name, j in zip(robot.joint_names, q):
            p.resetJointState(body, names[name], j, physicsClientId=cid)
        for jname, value in (robot.spec.get("locked_joints") or {}).items():
            p.resetJointState(body, names[jname], value, physicsClientId=cid)
        for link, j in index.items():
            st = p.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=cid)
            R, pos = robot.frame_pose(q, link)
            assert np.allclose(pos, st[4], atol=1e-6), link
            assert np.allclose(R, Rotation.from_quat(st[5]).as_matrix(), atol=1e-6), link


def test_sphere_jacobians_finite_differences(any_robot):
    robot = any_robot
    q = np.random.default_rng(1).uniform(robot.lower, robot.upper)
    J = robot.sphere_jacobians(q)
    h = 1e-6
    Jn = np.stack([(robot.sphere_centers(q + h * e) - robot.sphere_centers(q - h * e)) / (2 * h)
                   for e in np.eye(robot.n_dof)], axis=-1)
    assert J.shape == (len(robot.sphere_radius), 3, robot.n_dof)
    assert np.allclose(J, Jn, atol=1e-8)


def test_frame_jacobian_finite_differences(robot):
    q = np.random.default_rng(2).uniform(robot.lower, robot.upper)
    J = robot.frame_jacobian(q)
    h = 1e-6
    for i, e in enumerate(np.eye(robot.n_dof)):
        Rp, pp = robot.frame_pose(q + h * e)
        Rm, pm = robot.frame_pose(q - h * e)
        assert np.allclose((pp - pm) / (2 * h), J[:3, i], atol=1e-8)
        w = Rotation.from_matrix(Rp @ Rm.T).as_rotvec() / (2 * h)  # world-frame angular velocity
        assert np.allclose(w, J[3:, i], atol=1e-6)


def _chain_fk(chain, q):
    T = []
    for i in range(len(q)):
        Rz = np.eye(4)
        Rz[:3, :3] = Rotation.from_rotvec(chain.axis[i] * q[i]).as_matrix()
        base = np.eye(4) if chain.parent[i] < 0 else T[chain.parent[i]]
        T.append(base @ chain.placement[i] @ Rz)
    return T


def test_chain_arrays_reproduce_pinocchio(any_robot):
    robot = any_robot
    ch = robot.chain
    q = np.random.default_rng(3).uniform(robot.lower, robot.upper)
    T = _chain_fk(ch, q)
    centers = np.array([((np.eye(4) if j < 0 else T[j]) @ np.r_[o, 1.0])[:3]
                        for j, o in zip(ch.sphere_joint, ch.sphere_offset)])
    assert np.allclose(centers, robot.sphere_centers(q), atol=1e-12)
    Tg = T[ch.grasp_joint] @ ch.grasp_placement
    R, pos = robot.frame_pose(q)
    assert np.allclose(Tg[:3, :3], R, atol=1e-12) and np.allclose(Tg[:3, 3], pos, atol=1e-12)
    assert np.allclose(ch.sphere_radius, robot.sphere_radius)


def test_iiwa_is_data_only():
    robot = load_robot("iiwa")
    assert robot.n_dof == 7 and robot.grasp_frame == "iiwa_grasptarget"
    R7, p7 = robot.frame_pose(robot.nominal, "lbr_iiwa_link_7")
    R, pos = robot.frame_pose(robot.nominal)
    assert np.allclose(R, R7) and np.allclose(pos, p7 + 0.11 * R7[:, 2])
    assert len(robot.sphere_radius) >= 40


def test_link_poses_cover_collision_links(robot):
    poses = robot.link_poses(robot.nominal)
    assert set(poses) == set(robot.collision_links)
    R, pos = poses["panda_link0"]
    assert np.allclose(R, np.eye(3)) and np.allclose(pos, 0.0)
