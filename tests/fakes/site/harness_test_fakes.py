"""Test-only plugin: a fast fake optimizer that injects real faults, and executor test tasks.

Found through a real entry point (``harness_test_fakes-0.1.dist-info/entry_points.txt``, group
``harness``) when this directory is on ``sys.path``/``PYTHONPATH``; the fixtures in
``tests/fakes/plugin.py`` put it there for one test and take it away again, and every worker
process (spawned pool, dask LocalCluster) inherits it. Production code has no test switch.

Faults are chosen per goal by a hash of the goal configuration (:func:`selected`), so a test can
predict which runs fail without relying on task order. Environment variables (not parameters, so
they do not change run keys):

``HARNESS_FAKE_CALL_LOG``   append one line per ``solve`` call (counts optimizer calls)
``HARNESS_FAKE_STATE_DIR``  marker files for faults that fire once per goal (``exit_once``)
"""

from __future__ import annotations

import hashlib
import os
import signal
import time

import numpy as np

from harness import hookimpl
from harness.api import Optimizer, OptimizerResult

FAULTS = (None, "raise", "nan", "exit", "exit_once", "sigkill", "hang")


def goal_digest(goal) -> str:
    return hashlib.sha256(np.round(np.asarray(goal, dtype=float), 9).tobytes()).hexdigest()


def selected(goal, fraction: float) -> bool:
    """Whether the fault applies to the run towards ``goal`` (deterministic, order-free)."""
    return int(goal_digest(goal)[:8], 16) / 16**8 < fraction


def _log_call(tag: str) -> None:
    path = os.environ.get("HARNESS_FAKE_CALL_LOG")
    if path:
        with open(path, "a") as f:  # O_APPEND: lines from several processes do not interleave
            f.write(f"{os.getpid()} {tag}\n")


def _fire(fault: str, tag: str) -> None:
    if fault == "raise":
        raise RuntimeError(f"injected fault in solve ({tag[:8]})")
    if fault == "exit":
        os._exit(17)
    if fault == "exit_once":
        marker = os.path.join(os.environ["HARNESS_FAKE_STATE_DIR"], tag)
        if not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(17)
    if fault == "sigkill":
        os.kill(os.getpid(), signal.SIGKILL)
    if fault == "hang":
        time.sleep(3600)


class FakeOptimizer(Optimizer):
    """Straight line start -> goal plus seeded noise; cost = squared-difference smoothness.

    ``random_state`` is left ``None`` by the suite, so the harness sets it from the run key.
    """

    name = "fake_optimizer"
    version = "1"

    def __init__(self, n_waypoints=16, noise=0.01, delay_s=0.0, fault=None, fault_fraction=0.0,
                 random_state=None):
        self.n_waypoints = n_waypoints
        self.noise = noise
        self.delay_s = delay_s
        self.fault = fault
        self.fault_fraction = fault_fraction
        self.random_state = random_state

    def solve(self, problem, init=None):
        t0 = time.perf_counter()
        tag = goal_digest(problem.goal)
        _log_call(tag)
        if self.fault not in FAULTS:
            raise ValueError(f"unknown fault {self.fault!r}")
        if self.fault and selected(problem.goal, self.fault_fraction):
            _fire(self.fault, tag)
        if self.delay_s:
            time.sleep(self.delay_s)
        rng = np.random.default_rng(self.random_state)
        s = np.linspace(0.0, 1.0, self.n_waypoints)[:, None]
        start, goal = np.asarray(problem.start, float), np.asarray(problem.goal, float)
        traj = (1 - s) * start + s * goal
        if init is not None:
            init = np.asarray(init, float)
            idx = np.linspace(0, len(init) - 1, self.n_waypoints)
            traj = np.stack([np.interp(idx, np.arange(len(init)), init[:, j]) for j in range(init.shape[1])], 1)
        traj[1:-1] += self.noise * rng.standard_normal(traj[1:-1].shape)
        prior = float(0.5 * np.sum(np.diff(traj, axis=0) ** 2))
        obstacle = float(rng.uniform(0.0, 1.0))
        cost = prior + obstacle
        if self.fault == "nan" and selected(problem.goal, self.fault_fraction):
            cost = float("nan")
        return OptimizerResult(trajectory=traj, cost=cost, cost_prior=prior, cost_obstacle=obstacle,
                               status="converged", iterations=1, wall_s=time.perf_counter() - t0,
                               goal=traj[-1].copy(), collision_free=True)


@hookimpl
def harness_register_optimizers(register):
    register("fake_optimizer", FakeOptimizer)


# ---------------------------------------------------------------------------------------------
# Tasks for executor tests (items are dicts; picklable by reference from this module)
# ---------------------------------------------------------------------------------------------
def task(item: dict):
    """Deterministic work keyed by ``item["value"]``, with an optional fault."""
    fault = item.get("fault")
    if fault:
        _fire(fault, f"task-{item['value']}")
    if item.get("sleep"):
        time.sleep(item["sleep"])
    rng = np.random.default_rng(np.random.SeedSequence(item["value"]))
    x = rng.standard_normal((32, 7))
    return {"value": item["value"], "digest": hashlib.sha256((x @ x.T).tobytes()).hexdigest(),
            "pid": os.getpid(), "threads": os.environ.get("OMP_NUM_THREADS")}


def raising_task(item):
    raise KeyError(f"task {item} raised")


def warm_up_logged(item) -> None:
    """An executor warm-up: one line (pid) per call in ``HARNESS_FAKE_WARM_LOG``."""
    with open(os.environ["HARNESS_FAKE_WARM_LOG"], "a") as f:
        f.write(f"{os.getpid()}\n")


def task_leaving_traces(item: dict):
    """:func:`task`, also writing ``item["text"]`` to stderr without a newline (it stays in the
    stream's buffer) and registering an exit handler that would create ``item["marker"]``."""
    import atexit
    import sys

    sys.stderr.write(item["text"])
    atexit.register(lambda: open(item["marker"], "w").close())
    return task(item)


def task_with_attribute_warm_up(item: dict):
    return task(item)


task_with_attribute_warm_up.warm_up = warm_up_logged  # the old protocol: executors must ignore it
