"""Compile the optimizer's kernels once, in the background, while the goal sets are built.

An optimizer plugin may compile code on first use (the built-in ones: numba kernels, cached on
disk, tens of seconds into an empty cache and well under a second from it). Left alone, every
worker process compiles the same kernels at the same time on its first run, and the screen says
nothing. Instead, :class:`KernelWarmUp` runs the plugin's ``warm_up(robot_name)``
(:func:`harness.api.optimizer_warm_up`) in background processes started before the goal sets, so
the compile overlaps the IK; before the first optimizer run the driver waits for them and, if that
takes more than a moment, says what it waits for. The workers then load the kernels from the
cache. A warm-up that fails is ignored: the runs meet the same problem and report it.

An optimizer whose factory lists ``warm_up_parts`` (independent pieces of its warm-up, each
``warm_up(robot_name, part)``) has them compiled side by side, one process per part up to the
machine's cores (the built-in CHOMP: two parts of about equal compile time, so an empty cache
fills in about half the time); one without runs ``warm_up(robot_name)`` in one process.

Only a cluster on other machines (a dask scheduler address) gains nothing from a local compile:
there the warm-up is skipped and each worker warms itself up as before. Nor does a driver whose
numba cache already holds every kernel the last warm-up compiled, for an optimizer whose warm-up
is nothing but that cache (harness/warmup_record.py): the processes would only load the kernels
that each worker loads again, about 2.5 s of CPU each while the goal sets are built.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger("harness.warmup")

MESSAGE = ("waiting for the optimizer's kernels: numba compiles them on the first run of a checkout "
           "or after a kernel change (once; cached on disk for later runs)")


def _factory(optimizer_name: str, origin: str):
    from harness.experience import _optimizer_factory

    return _optimizer_factory(optimizer_name, origin)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))  # the cores this process may use, not the machine's
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


def warm_up_parts(factory, cores: int | None = None) -> list:
    """The warm-up's processes: one list of parts each (``[None]``: the whole ``warm_up(robot)``).

    The factory's ``warm_up_parts`` dealt round-robin over at most ``cores`` processes (default:
    the machine's); a factory without parts, or a single core, gives one process doing everything.
    """
    from harness.api import optimizer_warm_up_parts

    parts = optimizer_warm_up_parts(factory)
    n = min(len(parts), cores or _cores())
    if n <= 1:
        return [[None]]
    return [list(parts[i::n]) for i in range(n)]


def _compile(optimizer_name: str, origin: str, robot_name: str, parts: list, parent_death_signal: bool,
             record: str | None = None) -> None:
    """In a background process: the optimizer's warm-up (these ``parts`` of it), as a worker would
    run it; then, for a numba-only warm-up, its record at ``record`` (harness/warmup_record.py)."""
    from harness.api import optimizer_warm_up
    from harness.allocator import keep_freed_memory
    from harness.executors import _set_parent_death_signal, single_thread_environment

    if parent_death_signal:  # a killed driver leaves no compiling orphan behind, as with the workers
        _set_parent_death_signal()
    single_thread_environment()  # the same thread limits (and so the same compiled code paths) as a worker
    keep_freed_memory()
    factory = _factory(optimizer_name, origin)
    hook = optimizer_warm_up(factory)
    if hook is None:
        return
    for part in parts:
        if part is None:
            hook(robot_name)
        else:
            hook(robot_name, part)
    if record is not None:
        from pathlib import Path

        from harness.warmup_record import write_record

        write_record(Path(record), factory)


def _records(factory, optimizer_name: str, robot_name: str, groups: list) -> list | None:
    """The record paths of the warm-up's processes, ``None`` when the warm-up is not numba-only."""
    from harness.api import optimizer_warm_up_numba_only
    from harness.warmup_record import record_path

    if not optimizer_warm_up_numba_only(factory):
        return None
    return [record_path(factory, optimizer_name, robot_name, i, len(groups)) for i in range(len(groups))]


class KernelWarmUp:
    """The optimizer's warm-up in background processes (see the module docstring).

    Use as ``warm = KernelWarmUp(...).start()`` before the goal sets and ``warm.wait()`` before
    the first optimizer run; ``stop()`` ends it when no run is left to compute.
    """

    def __init__(self, optimizer_name: str, origin: str, robot_name: str, executor=None):
        self.args = (optimizer_name, origin, robot_name)
        remote = getattr(executor, "kind", "") == "dask" and getattr(executor, "scheduler", None)
        self.enabled = not remote
        self.skipped = False  # numba's cache already held what the last warm-up compiled
        self._procs: list = []

    def start(self) -> KernelWarmUp:
        if self.enabled:
            import multiprocessing
            import threading

            records = None
            try:
                factory = _factory(self.args[0], self.args[1])
                groups = warm_up_parts(factory)
                records = _records(factory, self.args[0], self.args[2], groups)
            except Exception:  # noqa: BLE001 - the runs meet the same problem and report it
                groups = [[None]]
            if records is not None:
                from harness.warmup_record import cache_serves

                if all(cache_serves(path, factory) for path in records):
                    # the workers load the same kernels from the cache before their first run
                    log.debug("numba's cache holds every kernel of the last warm-up: none is started")
                    self.skipped = True
                    return self
            ctx = multiprocessing.get_context("spawn")
            # PDEATHSIG fires when the thread that started the child exits: only safe from the main thread
            pdeath = threading.current_thread() is threading.main_thread()
            for i, parts in enumerate(groups):
                record = None if records is None else str(records[i])
                proc = ctx.Process(target=_compile, args=(*self.args, parts, pdeath, record), daemon=True,
                                   name=f"harness-kernel-warm-up-{i}")
                proc.start()
                self._procs.append(proc)
        return self

    def wait(self) -> None:
        """Block until the warm-up is over, saying so on stderr if it takes more than 2 s."""
        from harness.progress import Waiting

        if not self._procs:
            return
        if any(proc.is_alive() for proc in self._procs):
            with Waiting("kernels", MESSAGE, after_s=2.0):
                for proc in self._procs:
                    proc.join()
        for proc in self._procs:
            proc.join()
            if proc.exitcode not in (0, None):
                log.debug("the kernel warm-up process %s exited with %s", proc.name, proc.exitcode)
        self._procs = []

    def before_runs(self, specs: list, store, fresh: bool) -> None:
        """Before the experience: wait when some run is to be computed, else end the warm-up."""
        if not self._procs:
            return
        if fresh or any(spec.key not in store for spec in specs):
            self.wait()
        else:
            self.stop()

    def stop(self) -> None:
        for proc in self._procs:
            if proc.is_alive():
                proc.kill()
        for proc in self._procs:
            proc.join(5)
        self._procs = []
