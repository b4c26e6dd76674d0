"""Compile the optimizer's kernels once, in the background, while the goal sets are built.

An optimizer plugin may compile code on first use (the built-in ones: numba kernels, cached on
disk, tens of seconds into an empty cache and well under a second from it). Left alone, every
worker process compiles the same kernels at the same time on its first run, and the screen says
nothing. Instead, :class:`KernelWarmUp` runs the plugin's ``warm_up(robot_name)``
(:func:`harness.api.optimizer_warm_up`) once, in one background process started before the goal
sets, so the compile overlaps the IK; before the first optimizer run the driver waits for it and,
if that takes more than a moment, says what it waits for. The workers then load the kernels from
the cache. A warm-up that fails is ignored: the runs meet the same problem and report it.

Only a cluster on other machines (a dask scheduler address) gains nothing from a local compile:
there the warm-up is skipped and each worker warms itself up as before.
"""

from __future__ import annotations

import logging

log = logging.getLogger("harness.warmup")

MESSAGE = ("waiting for the optimizer's kernels: numba compiles them on the first run of a checkout "
           "or after a kernel change (once; cached on disk for later runs)")


def _compile(optimizer_name: str, origin: str, robot_name: str, parent_death_signal: bool) -> None:
    """In the background process: the optimizer's warm-up, as a worker would run it."""
    from harness.api import optimizer_warm_up
    from harness.executors import _set_parent_death_signal, single_thread_environment
    from harness.experience import _optimizer_factory

    if parent_death_signal:  # a killed driver leaves no compiling orphan behind, as with the workers
        _set_parent_death_signal()
    single_thread_environment()  # the same thread limits (and so the same compiled code paths) as a worker
    hook = optimizer_warm_up(_optimizer_factory(optimizer_name, origin))
    if hook is not None:
        hook(robot_name)


class KernelWarmUp:
    """The optimizer's warm-up in a background process (see the module docstring).

    Use as ``warm = KernelWarmUp(...).start()`` before the goal sets and ``warm.wait()`` before
    the first optimizer run; ``stop()`` ends it when no run is left to compute.
    """

    def __init__(self, optimizer_name: str, origin: str, robot_name: str, executor=None):
        self.args = (optimizer_name, origin, robot_name)
        remote = getattr(executor, "kind", "") == "dask" and getattr(executor, "scheduler", None)
        self.enabled = not remote
        self._proc = None

    def start(self) -> KernelWarmUp:
        if self.enabled:
            import multiprocessing
            import threading

            ctx = multiprocessing.get_context("spawn")
            # PDEATHSIG fires when the thread that started the child exits: only safe from the main thread
            pdeath = threading.current_thread() is threading.main_thread()
            self._proc = ctx.Process(target=_compile, args=(*self.args, pdeath), daemon=True,
                                     name="harness-kernel-warm-up")
            self._proc.start()
        return self

    def wait(self) -> None:
        """Block until the warm-up is over, saying so on stderr if it takes more than 2 s."""
        from harness.progress import Waiting

        if self._proc is None:
            return
        if self._proc.is_alive():
            with Waiting("kernels", MESSAGE, after_s=2.0):
                self._proc.join()
        self._proc.join()
        if self._proc.exitcode not in (0, None):
            log.debug("the kernel warm-up process exited with %s", self._proc.exitcode)
        self._proc = None

    def before_runs(self, specs: list, store, fresh: bool) -> None:
        """Before the experience: wait when some run is to be computed, else end the warm-up."""
        if self._proc is None:
            return
        if fresh or any(spec.key not in store for spec in specs):
            self.wait()
        else:
            self.stop()

    def stop(self) -> None:
        if self._proc is not None:
            if self._proc.is_alive():
                self._proc.kill()
            self._proc.join(5)
            self._proc = None
