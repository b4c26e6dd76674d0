"""The obstacle field and the collision checker a run reuses are shared within a thread only.

Both are overwritten by every call (the field's scratch buffers, the checker's fcl transforms), and
a dask worker may run several runs at once in threads (a cluster's workers with ``nthreads > 1``,
a timed-out run still going on in its thread), so two threads must never get the same object,
while the runs of one thread share one (what makes reusing them pay).
"""

from __future__ import annotations

import threading

from harness_plugins.optimizers.chomp import Chomp, _collision_checker

from harness.api import Problem
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene

SCENE = Scene(table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
              target=Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3)))


def _shared_objects():
    robot = load_robot("panda")
    problem = Problem(robot, SCENE, robot.nominal, robot.nominal)
    return Chomp().obstacle_field(problem), _collision_checker(robot, SCENE)


def test_one_thread_reuses_its_field_and_checker():
    first, second = _shared_objects(), _shared_objects()
    assert first[0] is second[0] and first[1] is second[1]


def test_another_thread_gets_its_own():
    here = _shared_objects()
    there: list = []
    worker = threading.Thread(target=lambda: there.append(_shared_objects()))
    worker.start()
    worker.join()
    assert there[0][0] is not here[0] and there[0][1] is not here[1]
    assert type(there[0][0]) is type(here[0])


def test_the_checkers_link_hulls_are_per_thread_too():
    # the checkers of one robot share its posed fcl hulls (RobotGeometry): per thread, or one
    # thread's query could test the links another thread just posed
    here = _shared_objects()[1].geometry
    there: list = []
    worker = threading.Thread(target=lambda: there.append(_shared_objects()[1].geometry))
    worker.start()
    worker.join()
    assert there[0] is not here and _shared_objects()[1].geometry is here


def test_the_robots_sphere_arrays_are_built_once_and_read_only():
    # every situation's field takes the same read-only sphere and group arrays (what may be shared
    # between threads: nothing writes them); they are the chain's, with its sphere groups
    import numpy as np
    from harness_plugins.optimizers.chomp_kernel import sphere_groups

    robot = load_robot("panda")
    other = Scene(table=SCENE.table, target=SCENE.target,
                  obstacles=(Box(size=(0.1, 0.1, 0.2), position=(0.5, 0.3, 0.3)),))
    fields = [Chomp().obstacle_field(Problem(robot, scene, robot.nominal, robot.nominal)) for scene in (SCENE, other)]
    spheres = [f.args[3:9] for f in fields]
    assert all(a is b for a, b in zip(*spheres, strict=True))
    assert not any(a.flags.writeable for a in spheres[0])
    chain = robot.chain
    expected = (chain.sphere_joint, chain.sphere_offset, chain.sphere_radius, *sphere_groups(chain))
    assert all(np.array_equal(a, b) for a, b in zip(spheres[0], expected, strict=True))
