"""Where optimizer runs execute: ``serial``, ``process`` (default) or ``dask`` (docs/design.md §7).

Every executor has the same contract::

    with make_executor("process", workers=2) as ex:
        for item, result in ex.run(fn, items, window=8, timeout_s=120, retries=1):
            ...   # result is fn(item), or a RunFailure

* ``items`` is consumed lazily: at most ``window`` items are in flight, so a generator may decide at
  submission time what still needs computing. A :class:`Feed` may also grow while its results come
  back: the consumer puts (:meth:`Feed.put`) items that depend on results it has seen (the methods
  stage's refit of a method once its validation search is back), and the run ends when the feed is
  empty and nothing is in flight.
* Results stream back as they finish (not in input order).
* A worker that dies while running an item (``os._exit``, SIGKILL, a segfault) costs that item one
  attempt; after ``1 + retries`` attempts it comes back as ``RunFailure("crashed")``. The other items
  are not affected and the pool or cluster replaces the worker.
* An item running longer than ``timeout_s`` comes back as ``RunFailure("timeout")``; its worker is
  killed and replaced (not retried: a hang is a property of the run).
* An exception escaping ``fn`` comes back as ``RunFailure("error")`` with the traceback.

``fn`` and the items must be picklable by reference (module-level functions). ``warm_up`` (a
keyword of :meth:`Executor.run`, also module-level) is per-process set-up: each worker process
calls ``warm_up(item)`` once before its first item, outside the time limit (model loading,
compilation). Workers run with one
BLAS/OpenMP thread each: runs are single-threaded by design and results must not depend on the
thread count. This module imports no numerical library at import time, so a worker sets its thread
limits before numpy loads.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import pickle
import queue
import signal
import sys
import threading
import time
import traceback
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from harness.allocator import keep_freed_memory
from harness.collector import freeze_imports, manage

if TYPE_CHECKING:
    from typing_extensions import Self

log = logging.getLogger("harness.executors")

THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS",
              "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")
KINDS = ("serial", "process", "dask")
WARM_UP_TIMEOUT_S = 600.0  # imports and per-process set-up before a worker's first run
_START_FAILURES_ALLOWED = 3  # consecutive worker deaths before "ready": the pool cannot start


class Feed:
    """The items of an :meth:`Executor.run` that its consumer adds to while results stream back.

    An ordinary iterator that is exhausted stays exhausted; a feed that is empty now may get more
    items from the consumer's code between two results, so an executor asks it again before it
    ends the run (which it does once the feed is empty and no item is in flight; an item put later
    than that is never run). Not thread-safe: the consumer puts from the thread that iterates the
    results.
    """

    def __init__(self, items: Iterable[Any] = ()):
        self._items: deque[Any] = deque(items)

    def put(self, item: Any, first: bool = False) -> None:
        """Add ``item`` at the end of the feed, or ``first`` (taken before the items already in it)."""
        if first:
            self._items.appendleft(item)
        else:
            self._items.append(item)

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Feed:
        return self

    def __next__(self) -> Any:
        if not self._items:
            raise StopIteration
        return self._items.popleft()


def _exhausted(source: Iterator[Any]) -> bool:
    """Whether a source that just raised ``StopIteration`` is done for good (a :class:`Feed` is not)."""
    return not isinstance(source, Feed)


@dataclass(frozen=True)
class RunFailure:
    """An item that produced no result: ``status`` is ``crashed``, ``timeout`` or ``error``."""

    status: str
    message: str
    attempts: int = 1


# The executor itself cannot work: a HarnessError (exit 2), defined with the others.
from harness.errors import ExecutorError  # noqa: E402,F401  (re-exported: harness.executors.ExecutorError)


class RunTimeout(BaseException):
    """Raised inside a serial run when its time is up; a BaseException so ``except Exception``
    in the run cannot swallow it."""


def single_thread_environment() -> None:
    """Limit BLAS/OpenMP/numba to one thread in this process (env for libraries not loaded yet,
    threadpoolctl for the ones already loaded)."""
    for name in THREAD_ENV:
        os.environ[name] = "1"
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)
    except ImportError:  # pragma: no cover - threadpoolctl ships with scikit-learn
        pass


def _call(fn: Callable[[Any], Any], item: Any) -> Any:
    try:
        return fn(item)
    except Exception:  # noqa: BLE001 - any failure of an item is that item's result
        return RunFailure("error", traceback.format_exc())


class Executor:
    """Base class: see the module docstring for the contract of :meth:`run`."""

    kind = "executor"
    workers = 1
    #: Its workers run on this machine and can read the driver's cache directory (the methods
    #: stage's fits load stored trajectories there; harness/methods_stage.py).
    reads_driver_files = True

    @property
    def default_window(self) -> int:
        """Items in flight that keep every worker busy without queueing the whole workload."""
        return 2 * self.workers

    def run(self, fn: Callable[[Any], Any], items: Iterable[Any], window: int | None = None,
            timeout_s: float | None = None, retries: int = 0,
            warm_up: Callable[[Any], Any] | None = None) -> Iterator[tuple[Any, Any]]:
        raise NotImplementedError

    def start_workers(self) -> None:
        """Start the workers now instead of at the first item, for a caller that knows work is
        coming and has work of its own to do meanwhile (a run: loading the suite's robot and
        checking numba's cache); optional, a no-op by default."""

    def close(self) -> None:
        pass

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(workers={self.workers})"


# ---------------------------------------------------------------------------------------------
# serial
# ---------------------------------------------------------------------------------------------
class SerialExecutor(Executor):
    """Runs items one after another in the calling process (for debugging).

    The timeout uses ``SIGALRM`` and so applies only on the main thread of a POSIX process, and
    only to Python code (a call stuck inside a C extension returns first). A run that kills its
    process kills the caller: use ``process`` to survive crashes.
    """

    kind = "serial"

    def __init__(self):
        self._warmed: set = set()

    def run(self, fn, items, window=None, timeout_s=None, retries=0, warm_up=None):
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:  # pragma: no cover
            threadpool_limits = None
        # the same thread count as in the workers, so serial and parallel results agree bit for bit
        limits = threadpool_limits(limits=1) if threadpool_limits else None
        try:
            for item in items:
                warm_once(warm_up, item, self._warmed)
                yield item, self._one(fn, item, timeout_s)
        finally:
            if limits is not None:
                limits.restore_original_limits()

    @staticmethod
    def _one(fn, item, timeout_s):
        use_alarm = (timeout_s is not None and math.isfinite(timeout_s) and hasattr(signal, "setitimer")
                     and threading.current_thread() is threading.main_thread())
        if not use_alarm:
            return _call(fn, item)

        def on_alarm(signum, frame):
            raise RunTimeout()

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, float(timeout_s))
        try:
            return _call(fn, item)
        except RunTimeout:
            return RunFailure("timeout", f"the run took longer than {timeout_s:g} s and was stopped")
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


# ---------------------------------------------------------------------------------------------
# process: one pipe per worker, so a crash or a timeout is attributed to exactly one item
# ---------------------------------------------------------------------------------------------
def _set_parent_death_signal() -> None:
    """Linux: SIGKILL this worker when the driver dies, so a killed driver leaves no orphans."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:  # the driver died before prctl took effect
            os._exit(1)
    except OSError:
        pass


def _name(obj: Any) -> str | None:
    """``module.qualname`` of a function, or of an instance's class (a callable object)."""
    if obj is None:
        return None
    named = obj if hasattr(obj, "__qualname__") else type(obj)
    return f"{named.__module__}.{named.__qualname__}"


def warm_once(hook: Callable[[Any], Any] | None, item: Any, done: set) -> None:
    """Call ``hook(item)`` once per process and hook (the ``warm_up`` given to :meth:`Executor.run`).

    Per-process set-up a run needs (imports, models, compiled kernels) belongs there: it then
    happens once per worker and outside the run's time limit. A failing warm-up is ignored;
    the run itself will meet the same problem and report it.
    """
    if hook is None:
        return
    name = _name(hook)
    if name in done:
        return
    done.add(name)
    try:
        hook(item)
    except Exception:
        log.debug("warm-up of %s failed", name, exc_info=True)


def _released() -> None:
    """End a worker whose pipe the driver closed: every result it computed has been sent.

    It leaves with ``os._exit`` after flushing its streams, skipping the interpreter's teardown of
    what the runs and fits imported (torch, numba, scikit-learn, pinocchio): ~0.5 s that the end of
    every run waited for in ``close``. Nothing of the run is lost with it: the driver commits a row
    only once its artifact is durable, written by the worker or by the driver itself
    (docs/design.md §7), and the worker's background writer is a daemon thread, which a normal
    exit does not wait for either.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    logging.shutdown()
    os._exit(0)


def _worker_main(conn, parent_death_signal: bool) -> None:
    """Worker loop: receive pickled (task id, fn, warm-up, item); reply the result.

    Before the first item of each (fn, warm-up) pair, whose unpickling imports fn's module and
    whose warm-up runs, the worker also says "started" once both are done: the run's time limit
    starts there. Any later item starts as soon as the one before it is finished, which the
    driver knows from its result, so it costs no message (the driver mirrors the same rule).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
    if parent_death_signal:
        _set_parent_death_signal()
    single_thread_environment()
    keep_freed_memory()  # before the imports and runs that allocate (harness/allocator.py)
    manage()  # what the tasks import is frozen out of the collector's scans (harness/collector.py)
    conn.send_bytes(pickle.dumps(("ready", os.getpid())))
    warmed: set = set()
    signalled: set = set()  # (fn, warm-up) pairs this worker said "started" for
    while True:
        try:
            payload = conn.recv_bytes()
        except (EOFError, OSError):
            _released()  # the driver closed the pool, or went away
        task_id = None
        try:
            # unpickling imports fn's module: part of the warm-up, not of the run's time
            task_id, fn, hook, item = pickle.loads(payload)
            warm_once(hook, item, warmed)
        except Exception:  # noqa: BLE001 - reported as the item's error
            result: Any = RunFailure("error", "cannot unpickle the task in the worker:\n" + traceback.format_exc())
        else:
            key = (_name(fn), _name(hook))
            if key not in signalled:
                signalled.add(key)
                try:
                    conn.send_bytes(pickle.dumps(("started", task_id)))
                except (BrokenPipeError, OSError):
                    return
            result = _call(fn, item)
            freeze_imports()  # after a task that imported (the first runs, the first fits): no-op else
        try:
            out = pickle.dumps(("result", task_id, result), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # noqa: BLE001 - reported as the item's error
            out = pickle.dumps(("result", task_id,
                                RunFailure("error", "cannot pickle the result:\n" + traceback.format_exc())))
        try:
            conn.send_bytes(out)
        except (BrokenPipeError, OSError):
            return


@dataclass
class _Task:
    id: int
    item: Any
    payload: bytes = b""
    attempts: int = 0
    submitted: float = 0.0
    key: tuple = ()  # (fn, warm-up) names: the worker says "started" for the first of each


class _Worker:
    """One worker process and the items sent to it, oldest (running) first."""

    def __init__(self, ctx, index: int):
        parent, child = ctx.Pipe(duplex=True)
        # PDEATHSIG fires when the *thread* that forked exits: only safe from the main thread
        pdeath = threading.current_thread() is threading.main_thread()
        self.process = ctx.Process(target=_worker_main, args=(child, pdeath), daemon=True,
                                   name=f"harness-worker-{index}")
        self.process.start()
        child.close()
        self.conn = parent
        self.ready = False
        self.tasks: deque[_Task] = deque()
        self.deadline = math.inf
        self.started = False  # the oldest task is past its warm-up and running
        self.signalled: set = set()  # task keys this worker has said "started" for (see _worker_main)

    def send(self, task: _Task, timeout: float) -> None:
        self.conn.send_bytes(task.payload)
        task.attempts += 1
        self.tasks.append(task)
        if len(self.tasks) == 1:
            self._arm(time.monotonic(), timeout)

    def _arm(self, now: float, timeout: float) -> None:
        """The oldest task starts now: on its own clock when the worker is warm for it, else
        only the (generous) warm-up limit applies until the worker says "started"."""
        if self.tasks[0].key in self.signalled:
            self.deadline, self.started = now + timeout, True
        else:
            self.deadline, self.started = now + max(timeout, WARM_UP_TIMEOUT_S), False

    def kill(self) -> None:
        try:
            self.process.kill()
        except (OSError, ValueError):
            pass
        self.process.join(5)
        self.conn.close()

    def describe_exit(self) -> str:
        self.process.join(1)
        code = self.process.exitcode
        if code is not None and code < 0:
            try:
                return f"killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exited with code {code}"


class _Watch:
    """Waits for the workers' pipes and process sentinels with one selector kept across waits.

    The driver waits once or twice per result; building a selector and registering every pipe
    each time (``multiprocessing.connection.wait``) was a visible part of its CPU per run
    (issue 19 item 3). Windows' pipes cannot be selected: there it falls back to ``wait``.
    """

    def __init__(self):
        import selectors

        self._events = selectors.EVENT_READ
        self._sel = selectors.DefaultSelector() if os.name != "nt" else None
        self._fds: dict[_Worker, tuple[int, int]] = {}

    def wait(self, watched: list[_Worker], timeout: float | None) -> tuple[set, set]:
        """(workers with a message, workers whose process ended) among ``watched``."""
        if self._sel is None:
            from multiprocessing.connection import wait

            ready = set(wait([w.conn for w in watched] + [w.process.sentinel for w in watched], timeout))
            return ({w for w in watched if w.conn in ready}, {w for w in watched if w.process.sentinel in ready})
        want = set(watched)
        for w in [w for w in self._fds if w not in want]:
            for fd in self._fds.pop(w):  # a discarded worker's fds may be closed (or reused) by now
                with contextlib.suppress(KeyError, ValueError):
                    self._sel.unregister(fd)
        for w in watched:
            if w not in self._fds:
                fds = (w.conn.fileno(), w.process.sentinel)
                self._sel.register(fds[0], self._events, (w, True))
                self._sel.register(fds[1], self._events, (w, False))
                self._fds[w] = fds
        messages, ended = set(), set()
        for key, _ in self._sel.select(timeout):
            w, is_pipe = key.data
            (messages if is_pipe else ended).add(w)
        return messages, ended

    def close(self) -> None:
        if self._sel is not None:
            self._sel.close()
        self._fds.clear()


class ProcessExecutor(Executor):
    """A pool of worker processes (``spawn``) on this machine, one item at a time each.

    Each worker is sent its next item while it still runs the current one (when the item is
    small), so it never waits for the driver to commit a result. Workers start on first use and
    live until :meth:`close`; anything a run caches per process (robot model, compiled kernels)
    is therefore built once per worker, not once per run.
    """

    kind = "process"
    depth = 2  # items sent ahead to one worker
    _PIPELINE_MAX_BYTES = 32 * 1024  # larger items go one at a time (the pipe would block)

    def __init__(self, workers: int | None = None):
        import multiprocessing

        self.workers = int(workers or os.cpu_count() or 1)
        if self.workers < 1:
            raise ValueError("workers must be >= 1")
        self._ctx = multiprocessing.get_context("spawn")
        self._pool: list[_Worker] = []
        self._started = 0
        self._start_failures = 0

    @property
    def default_window(self) -> int:
        return (self.depth + 1) * self.workers

    def start_workers(self) -> None:
        """Spawn the whole pool now: a worker takes ~0.7 s to start (a fresh interpreter importing
        the harness), which :meth:`run` otherwise waits for at its first item. Their "ready"
        messages are read by the next :meth:`run`, as for workers it starts itself."""
        while len(self._pool) < self.workers:
            self._spawn()

    def _spawn(self) -> _Worker:
        self._started += 1
        w = _Worker(self._ctx, self._started)
        self._pool.append(w)
        return w

    def _discard(self, w: _Worker, queue: deque | None = None) -> None:
        """Kill a worker. Items sent behind its running one go back to the front of ``queue``
        (never started: no attempt charged); the running one is the caller's to handle."""
        w.kill()
        self._pool.remove(w)
        if queue is not None:
            for task in reversed(list(w.tasks)[1:]):
                task.attempts -= 1
                queue.appendleft(task)
        w.tasks.clear()

    def run(self, fn, items, window=None, timeout_s=None, retries=0, warm_up=None):
        window = max(1, int(window or self.default_window))
        timeout = float(timeout_s) if timeout_s and math.isfinite(timeout_s) else math.inf
        key = (_name(fn), _name(warm_up))
        source = iter(items)
        exhausted = False
        queue: deque[_Task] = deque()  # retries first, then items taken from ``source``
        next_id = 0

        def feed() -> None:
            """Take items while the window has room, and hand them to ready workers, idle ones first."""
            nonlocal exhausted, next_id
            in_flight = sum(len(w.tasks) for w in self._pool)
            while not exhausted and in_flight + len(queue) < window:
                try:
                    item = next(source)  # ``source`` is consumed lazily
                except StopIteration:
                    exhausted = _exhausted(source)
                    break
                payload = pickle.dumps((next_id, fn, warm_up, item), protocol=pickle.HIGHEST_PROTOCOL)
                queue.append(_Task(next_id, item, payload, key=key))
                next_id += 1
            for depth in range(1, self.depth + 1):
                for w in list(self._pool):
                    if not queue:
                        return
                    if not w.ready or len(w.tasks) >= depth:
                        continue
                    if w.tasks and (len(queue[0].payload) > self._PIPELINE_MAX_BYTES
                                    or len(w.tasks[-1].payload) > self._PIPELINE_MAX_BYTES):
                        continue
                    task = queue.popleft()
                    try:
                        w.send(task, timeout)
                    except OSError:  # the worker died: this item was never sent
                        queue.appendleft(task)
                        if not w.tasks:
                            self._discard(w)
                        # else: its death is handled (and its running item charged) by _poll

        watch = _Watch()
        try:
            while True:
                feed()
                busy = [w for w in self._pool if w.tasks]
                starting = [w for w in self._pool if not w.ready]
                if not busy and not starting and not queue:
                    return
                # start workers for waiting items, up to the pool size
                idle = sum(1 for w in self._pool if w.ready and not w.tasks)
                for _ in range(min(self.workers - len(self._pool), len(queue) - len(starting) - idle)):
                    starting.append(self._spawn())
                # wait for a message, a death or the nearest deadline
                watched = busy + starting
                wait_s = min((w.deadline for w in busy), default=math.inf) - time.monotonic()
                messages, ended = watch.wait(watched, None if math.isinf(wait_s) else max(0.0, wait_s))
                finished: list[tuple[Any, Any]] = []
                for w in watched:
                    self._poll(w, w in messages, w in ended, timeout, retries, queue, finished)
                if finished:
                    feed()  # workers get their next items before the consumer commits these
                yield from finished
        finally:
            # abandoned items (interrupt, consumer stopped early): their workers are killed so
            # that no stale result can reach the next run()
            for w in [w for w in self._pool if w.tasks]:
                self._discard(w)
            watch.close()

    def _poll(self, w: _Worker, readable: bool, dead: bool, timeout: float, retries: int, queue: deque,
              finished: list) -> None:
        """Handle everything ``w`` has to say: messages, then death or a passed deadline."""
        heard = readable or dead  # else its sentinel said nothing: it is alive (no waitpid needed)
        drain = dead
        while readable:
            try:
                message = pickle.loads(w.conn.recv_bytes())
            except (EOFError, OSError):
                dead = True
                break
            now = time.monotonic()
            if message[0] == "ready":
                w.ready = True
                self._start_failures = 0
            elif message[0] == "started":  # warm-up done: the run's own clock starts now
                w.signalled.add(w.tasks[0].key)
                w.deadline, w.started = now + timeout, True
            else:
                task = w.tasks.popleft()
                finished.append((task.item, message[2]))
                if w.tasks:
                    w._arm(now, timeout)
                else:
                    w.deadline, w.started = math.inf, False
            if not drain:
                if w.process.is_alive():
                    # one message per wake-up: the selector is level-triggered, so a message
                    # still in the pipe wakes the next wait (Connection.poll builds a selector)
                    break
                drain = True  # it died: read everything it sent before handling its death
            try:
                readable = w.conn.poll(0)
            except (EOFError, OSError):
                dead = True
                break
        if dead or (heard and not w.process.is_alive()):
            how = w.describe_exit()
            if not w.tasks:
                self._discard(w, queue)
                if not w.ready:
                    self._start_failures += 1
                    if self._start_failures >= _START_FAILURES_ALLOWED:
                        raise ExecutorError(f"worker processes die on start-up ({how}); see their stderr above")
                return
            task = w.tasks[0]  # the oldest item was the one running: it is charged, the rest go back
            self._discard(w, queue)
            if task.attempts <= retries:
                log.warning("worker %s while running an item (attempt %d of %d); retrying it",
                            how, task.attempts, retries + 1)
                queue.appendleft(task)
                return
            finished.append((task.item, RunFailure(
                "crashed", f"the worker process {how} while running this item "
                f"(attempt {task.attempts} of {retries + 1})", task.attempts)))
            return
        if w.tasks and time.monotonic() >= w.deadline:
            task, started = w.tasks[0], w.started
            self._discard(w, queue)
            what = (f"the run took longer than {timeout:g} s" if started else
                    f"the worker's warm-up (imports, set-up) took longer than {max(timeout, WARM_UP_TIMEOUT_S):g} s")
            finished.append((task.item, RunFailure("timeout", f"{what}; its worker was stopped", task.attempts)))

    def close(self) -> None:
        for w in list(self._pool):
            try:
                w.conn.close()  # EOF: an idle worker exits by itself
            except OSError:
                pass
        deadline = time.monotonic() + 2.0
        for w in list(self._pool):
            w.process.join(max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.kill()
                w.process.join(5)
        self._pool.clear()


# ---------------------------------------------------------------------------------------------
# dask
# ---------------------------------------------------------------------------------------------
_DASK_WORKER_READY = False
_DASK_WARMED: set = set()


@dataclass(frozen=True)
class _TimedOut:
    worker: str | None


class _RunThread:
    """A long-lived daemon thread that runs a dask worker thread's items one at a time, so that
    :func:`_dask_task` can give up on one after its time limit.

    Long-lived because a run keeps per-thread state (the robot's pinocchio ``Data``, its posed fcl
    hulls, the obstacle field, the collision checker: ``tests/experience/test_threaded_runs.py``),
    built once per thread; a fresh thread per item rebuilt it for every run (+1.7 to 3.3 ms of a
    ~7 ms run, measured in process). A thread still busy with an item that ran out of time is
    left to the worker's restart, and the next item gets a new one.
    """

    def __init__(self):
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="harness-dask-run", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while True:
            fn, item, box, done = self._jobs.get()
            try:
                box.append(_call(fn, item))
            except BaseException:  # noqa: BLE001 - e.g. an item's SystemExit: its result, not this thread's end
                box.append(RunFailure("error", traceback.format_exc()))
            finally:
                done.set()

    def run(self, fn, item, timeout_s: float) -> tuple[bool, Any]:
        """``(True, result)``, or ``(False, None)`` when ``timeout_s`` passed first."""
        box: list[Any] = []
        done = threading.Event()
        self._jobs.put((fn, item, box, done))
        if not done.wait(timeout_s):
            return False, None
        return True, box[0]


_DASK_RUN_THREADS = threading.local()  # per dask worker thread: its _RunThread


def _dask_task(fn, hook, item, timeout_s: float | None):
    """Runs on a dask worker: the item in a helper thread (:class:`_RunThread`), given up on after
    ``timeout_s``."""
    global _DASK_WORKER_READY
    if not _DASK_WORKER_READY:
        single_thread_environment()
        _DASK_WORKER_READY = True
    warm_once(hook, item, _DASK_WARMED)
    if timeout_s is None or not math.isfinite(timeout_s):
        return _call(fn, item)
    runner = getattr(_DASK_RUN_THREADS, "runner", None)
    if runner is None:
        runner = _DASK_RUN_THREADS.runner = _RunThread()
    finished, result = runner.run(fn, item, timeout_s)
    if finished:
        return result
    _DASK_RUN_THREADS.runner = None  # busy with this item until the worker restarts
    try:
        from distributed import get_worker

        address = get_worker().address
    except Exception:  # noqa: BLE001 - no worker context (tests calling the function directly)
        address = None
    return _TimedOut(address)


class DaskExecutor(Executor):
    """Runs items on a ``distributed`` cluster: an existing scheduler, or a LocalCluster.

    The LocalCluster (one single-threaded worker process per core, loopback only, no dashboard)
    lives until :meth:`close`. Retries of crashed items are done here, so the LocalCluster is
    started with ``allowed-failures = 0`` and ``worker-saturation = 1.0`` (a worker holds only the
    item it runs, so a crash is charged to that item alone); a remote scheduler applies its own
    settings instead.
    A timed-out item's worker is restarted (its nanny starts a new process).
    """

    kind = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise ExecutorError(
                "the dask executor needs dask[distributed]: pip install 'goalset-harness[dask]'"
            ) from exc
        self.cluster = None
        self.scheduler = scheduler
        self.reads_driver_files = not scheduler  # a scheduler address may put workers anywhere
        self._last_restart = -math.inf
        try:
            if scheduler:
                self.client = Client(scheduler, timeout="30s")
                info = self.client.scheduler_info()
                self.workers = max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))
            else:
                self.workers = int(workers or os.cpu_count() or 1)
                # allowed-failures 0: retries are ours; worker-saturation 1.0: a worker holds only
                # the item it runs, so a worker killed by one item takes no queued innocent with it
                with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                                      "distributed.scheduler.worker-saturation": 1.0}):
                    self.cluster = LocalCluster(
                        n_workers=self.workers, threads_per_worker=1, processes=True,
                        dashboard_address=None, host="127.0.0.1", scheduler_port=0,
                        silence_logs=logging.ERROR,
                    )
                self.client = Client(self.cluster)
        except OSError as exc:
            raise ExecutorError(f"cannot reach the dask scheduler {scheduler or '(local)'}: {exc}") from exc

    def run(self, fn, items, window=None, timeout_s=None, retries=0, warm_up=None):
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        window = max(1, int(window or self.default_window))
        timeout = float(timeout_s) if timeout_s and math.isfinite(timeout_s) else None
        source = iter(items)
        tasks: dict[Any, _Task] = {}
        ac = as_completed()

        def submit(task: _Task) -> None:
            task.attempts += 1
            task.submitted = time.monotonic()
            fut = self.client.submit(_dask_task, fn, warm_up, task.item, timeout, pure=False,
                                     key=f"harness-run-{uuid.uuid4().hex}")
            tasks[fut] = task
            ac.add(fut)

        next_id = 0
        exhausted = False
        try:
            while True:
                while not exhausted and len(tasks) < window:
                    try:
                        item = next(source)
                    except StopIteration:
                        exhausted = _exhausted(source)
                        break
                    submit(_Task(next_id, item))
                    next_id += 1
                if not tasks:
                    return
                fut = next(ac)
                task = tasks.pop(fut)
                if fut.status == "error":
                    exc = fut.exception()
                    fut.release()
                    if isinstance(exc, KilledWorker):
                        if task.submitted < self._last_restart:
                            # the worker may have been one we restarted after a timeout: not
                            # this item's fault, so the attempt is not charged
                            task.attempts -= 1
                            submit(task)
                            continue
                        if task.attempts <= retries:
                            log.warning("a dask worker died while running an item (attempt %d of %d); retrying",
                                        task.attempts, retries + 1)
                            submit(task)
                            continue
                        yield task.item, RunFailure(
                            "crashed", f"the dask worker died while running this item "
                            f"(attempt {task.attempts} of {retries + 1}): {exc}", task.attempts)
                        continue
                    yield task.item, RunFailure("error", f"{type(exc).__name__}: {exc}", task.attempts)
                    continue
                result = fut.result()
                fut.release()
                if isinstance(result, _TimedOut):
                    self._restart([result.worker] if result.worker else [])
                    yield task.item, RunFailure(
                        "timeout", f"the run took longer than {timeout:g} s; its worker was restarted",
                        task.attempts)
                    continue
                yield task.item, result
        finally:
            if tasks:
                self.client.cancel(list(tasks))

    def _restart(self, workers: list[str]) -> None:
        if not workers:
            return
        try:
            self.client.restart_workers(workers, raise_for_error=False)
        except Exception as exc:  # noqa: BLE001 - the run's outcome is already decided
            log.warning("could not restart dask worker %s after a timeout: %s", workers, exc)
        self._last_restart = time.monotonic()

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()

    def __repr__(self) -> str:
        where = self.scheduler or "LocalCluster"
        return f"DaskExecutor({where}, workers={self.workers})"


class Counting(Executor):
    """``inner`` whose every result also ticks ``progress`` (a :class:`harness.progress.StageProgress`):
    how a stage that hands its work to an executor (the goal sets) shows its progress. Closing it
    leaves ``inner`` to its owner."""

    def __init__(self, inner: Executor, progress: Any):
        self.inner, self.progress = inner, progress
        self.kind, self.workers = inner.kind, inner.workers
        self.reads_driver_files = inner.reads_driver_files

    @property
    def default_window(self) -> int:
        return self.inner.default_window

    def run(self, fn, items, window=None, timeout_s=None, retries=0, warm_up=None):
        results = self.inner.run(fn, items, window=window, timeout_s=timeout_s, retries=retries, warm_up=warm_up)
        try:
            for item, result in results:
                self.progress.advance()
                yield item, result
        finally:
            results.close()  # abandoned early: the inner executor cleans up as if used directly


def make_executor(kind: str = "process", workers: int | None = None, scheduler: str | None = None) -> Executor:
    """Build an executor by name: ``serial``, ``process`` (all cores by default) or ``dask``.

    ``scheduler`` (``tcp://host:port``) selects an existing dask cluster; without it the dask
    executor starts a LocalCluster of ``workers`` processes for as long as the executor lives.
    """
    if kind == "serial":
        return SerialExecutor()
    if kind == "process":
        return ProcessExecutor(workers)
    if kind == "dask":
        return DaskExecutor(workers, scheduler)
    from harness.errors import BadInputError
    from harness.plugins import unknown_name_message

    raise BadInputError(unknown_name_message("executors", kind, list(KINDS)))
