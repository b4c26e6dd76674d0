"""The process's one robot (``load_robot``) gives each thread its own pinocchio ``Data``.

A kinematics call writes into ``Data`` and the next one reads what it wrote (a frame placement
after ``computeJointJacobians``), so two threads of a dask worker running runs side by side must
not share one; pickling keeps working (the thread-local state is rebuilt).
"""

from __future__ import annotations

import pickle
import threading

import numpy as np
import pinocchio as pin

from harness.world.robot import load_robot


def test_each_thread_has_its_own_data_and_keeps_it():
    robot = load_robot("panda")
    here = robot.data
    there: list = []
    worker = threading.Thread(target=lambda: there.extend([robot.data, robot.data]))
    worker.start()
    worker.join()
    assert robot.data is here
    assert there[0] is there[1] and there[0] is not here


def test_a_thread_between_two_calls_does_not_change_what_the_second_reads():
    robot = load_robot("panda")
    fid = robot.model.getFrameId(robot.grasp_frame)
    q1, q2 = robot.nominal, np.clip(robot.nominal + 0.4, robot.lower, robot.upper)
    expected = robot.frame_pose(q1)[1]
    pin.computeJointJacobians(robot.model, robot.data, q1)
    # another thread computes the kinematics of another configuration in between
    other = threading.Thread(target=lambda: pin.computeJointJacobians(robot.model, robot.data, q2))
    other.start()
    other.join()
    got = pin.updateFramePlacement(robot.model, robot.data, fid).translation
    assert np.array_equal(got, expected)


def test_a_robot_still_pickles():
    robot = load_robot("panda")
    copy = pickle.loads(pickle.dumps(robot))
    assert np.array_equal(copy.frame_pose(robot.nominal)[1], robot.frame_pose(robot.nominal)[1])
