"""The report's pictures drawn in a child process, so their memory never adds to the driver's.

pybullet's TinyRenderer keeps the visual meshes of every robot body it draws: about 50 MB per
Panda (measured: one robot 263 MiB peak, twelve 802 MiB, in a process holding 144 MiB before), and
the Fig. 4 picture draws one robot per goal. In the driver, which by then holds the experience,
the features and the fitted learners, that came on top of everything else and set the run's peak
memory. Inside :func:`render_process`, :func:`render_picture` sends each picture to one spawned
child process instead (it imports numpy, the robot model and pybullet, nothing else), and the
memory goes back to the system when the block ends. Outside the block it draws in-process.
"""

from __future__ import annotations

import contextlib
import contextvars
from typing import Iterator

_POOL: contextvars.ContextVar = contextvars.ContextVar("harness_render_pool", default=None)


@contextlib.contextmanager
def render_process() -> Iterator[None]:
    """Pictures drawn with :func:`render_picture` inside this block go to one child process."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        token = _POOL.set(pool)
        try:
            yield
        finally:
            _POOL.reset(token)


def _draw(picture, situation, width: int, height: int):
    """In the child: the robot model is rebuilt from its name (cached per process)."""
    from harness.quiet import import_pybullet_quietly

    import_pybullet_quietly()
    from harness.report.pictures import render_picture as draw
    from harness.world.robot import load_robot

    return draw(picture, situation, load_robot(situation.robot), width, height)


def render_picture(picture, situation, robot, width: int = 960, height: int = 720):
    """:func:`harness.report.pictures.render_picture`, in the child process of the enclosing
    :func:`render_process` if there is one (``robot`` is then the situation's, by name)."""
    pool = _POOL.get()
    if pool is None:
        from harness.report.pictures import render_picture as draw

        return draw(picture, situation, robot, width, height)
    return pool.submit(_draw, picture, situation, width, height).result()
