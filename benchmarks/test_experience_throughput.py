"""Experience throughput: optimizer runs/s of serial vs process executors (docs/design.md §8, issue 5 item 7).

Workload: 500 real Goal Set CHOMP runs (default parameters: 64 waypoints, up to 200 iterations)
on sampled Panda situations with IK-solved goal sets, from a cold cache, through the real store
(SQLite + fsynced .npz per run). Workers are started and warmed (imports, robot, numba cache)
before the clock starts, so runs/s is the steady state; start-up is reported separately.

The dask executor is measured against a LocalCluster of two worker processes (``dask-local-2``)
and against the address of a scheduler with two worker processes started as separate programs
(``dask-scheduler-2``, how a real cluster is used); both need the ``dask`` extra.

Targets (never asserted, see ``extra_info`` and the printed table):
>= 80 runs/s on 2 cores; >= 1.8x from 1 to 2 workers (issue 19 item 3: ``speedup_1_to_2`` in the
``process-2`` row's ``extra_info``); peak memory (driver + workers) <= 1 GiB.
CPU time per run (driver and workers) is recorded too: on a shared machine wall-clock runs/s
depend on the other load (also recorded), CPU per run does not. The driver's figure leaves out
the memory sampler's own thread (reading every process's PSS costs milliseconds a sample), and
the sampler reads once a second so that it takes little from the workers it measures.

``test_experience_scaling_1_to_2_alternating`` measures the 1 -> 2 ratio with both pools warm and
the runs built in alternating chunks, so that other load on a shared machine hits both alike.

Run with ``python -m pytest benchmarks/test_experience_throughput.py -s``.
"""

from __future__ import annotations

import contextlib
import os
import resource
import tempfile
import threading
import time

import numpy as np
import pytest

from tests.experience.dask_cluster import needs_dask

N_RUNS = int(os.environ.get("HARNESS_BENCH_RUNS", "500"))
RESULTS: dict[str, dict] = {}


class PeakMemory:
    """Peak memory of this process and all its descendants, sampled every second (reading PSS costs).

    ``peak_rss`` sums resident sets, counting shared pages (libraries, numba's LLVM) once per
    process; ``peak_pss`` (Linux) splits each shared page between the processes that map it,
    so the sum is the memory the machine actually spends.
    """

    def __init__(self):
        import psutil

        self._me = psutil.Process()
        self.peak_rss = self.peak_pss = 0
        self.cpu_s = 0.0  # CPU time of the sampling thread (not the driver's work)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _total(self) -> tuple[int, int]:
        import psutil

        rss = pss = 0
        for proc in [self._me, *self._me.children(recursive=True)]:
            with contextlib.suppress(psutil.Error):  # a worker exiting while sampled
                info = proc.memory_full_info()
                rss += info.rss
                pss += getattr(info, "pss", info.rss)
        return rss, pss

    def _sample(self) -> None:
        while not self._stop.wait(1.0):
            t0 = time.thread_time()
            rss, pss = self._total()
            self.peak_rss, self.peak_pss = max(self.peak_rss, rss), max(self.peak_pss, pss)
            self.cpu_s += time.thread_time() - t0

    def __enter__(self):
        self.peak_rss, self.peak_pss = self._total()
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def _cpu_self() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _cpu_children() -> float:
    """CPU seconds of the live worker processes (they are not waited for until close)."""
    import psutil

    total = 0.0
    for child in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):
            t = child.cpu_times()
            total += t.user + t.system
    return total


@pytest.fixture(scope="module")
def specs():
    """At least N_RUNS specs: situations sampled until their goal sets hold enough goals."""
    from harness.experience import make_spec
    from harness.plugins import get_plugin_manager
    from harness.suite import SplitSpec
    from harness.world.goalset import build_goal_set
    from harness.world.robot import load_robot
    from harness.world.situations import sample_situations

    plugins = get_plugin_manager()
    robot = load_robot("panda")
    out: list = []
    for situation in sample_situations("bench", SplitSpec(count=N_RUNS, seed=7), robot):
        gs = build_goal_set(robot, situation.scene(), np.asarray(situation.start), n_yaw=16,
                            seed=int(situation.key()[:8], 16))
        out += [make_spec(situation, g, 0.0, "goalset_chomp", {}, plugins) for g in gs.goals]
        if len(out) >= N_RUNS:
            break
    return out[:N_RUNS]


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    if not RESULTS:
        return
    print(f"\nexperience throughput, {N_RUNS} Goal Set CHOMP runs, cold cache, {os.cpu_count()} cores")
    for name, r in RESULTS.items():
        print(f"  {name:10s} {r['runs_per_s']:7.1f} runs/s  wall {r['wall_s']:6.2f} s  start-up "
              f"{r['startup_s']:5.2f} s  peak PSS {r['peak_pss_mib']:5.0f} MiB (RSS {r['peak_rss_mib']:5.0f})  CPU/run driver "
              f"{r['driver_cpu_ms_per_run']:5.1f} ms workers {r['worker_cpu_ms_per_run']:5.1f} ms  "
              f"load {r['load_average_1min']:.1f}  failures {r['failures']}")
    if "process-1" in RESULTS and "process-2" in RESULTS:
        print(f"  speed-up 1 -> 2 workers: {RESULTS['process-2']['runs_per_s'] / RESULTS['process-1']['runs_per_s']:.2f}x")


@contextlib.contextmanager
def _executor(kind: str, workers: int):
    """``dask-scheduler``: the dask executor given the address of a scheduler with ``workers``
    worker processes started for the benchmark (as on a real cluster); the others by name."""
    from harness.executors import make_executor

    if kind == "dask-scheduler":
        from tests.experience.dask_cluster import local_scheduler

        with local_scheduler(workers) as address, make_executor("dask", scheduler=address) as ex:
            yield ex
    else:
        with make_executor(kind, workers=workers) as ex:
            yield ex


@pytest.mark.parametrize("kind,workers", [
    ("serial", 1), ("process", 1), ("process", 2),
    pytest.param("dask", 2, marks=needs_dask), pytest.param("dask-scheduler", 2, marks=needs_dask),
], ids=["serial", "process-1", "process-2", "dask-local-2", "dask-scheduler-2"])
def test_experience_throughput(benchmark, specs, kind, workers):
    from harness.experience import build_experience
    from harness.store import Store

    name = kind if kind == "serial" else f"{kind}-{workers}"
    with PeakMemory() as mem, _executor(kind, workers) as ex:
        t0 = time.monotonic()
        with tempfile.TemporaryDirectory() as warm, Store.open(warm) as store:
            # warm every worker outside the clock (its warm-up loads the compiled kernels, ~1-2 s
            # of CPU): the executor hands the first idle worker up to two items, so one item per
            # worker could leave a worker cold and charge its warm-up to the timed runs
            build_experience(specs[-8 * workers:], store, ex, progress=False)
        startup = time.monotonic() - t0
        summaries = []

        def setup():
            d = tempfile.mkdtemp(prefix="harness-bench-")
            return (Store.open(d),), {}

        cpu = {}

        def run(store):
            driver0, workers0, sampler0 = _cpu_self(), _cpu_children(), mem.cpu_s
            try:
                _, summary = build_experience(specs, store, ex, progress=False)
            finally:
                store.close()
            cpu["workers"] = _cpu_children() - workers0
            cpu["driver"] = _cpu_self() - driver0 - (mem.cpu_s - sampler0)
            summaries.append(summary)

        benchmark.pedantic(run, setup=setup, rounds=1, iterations=1)
    summary = summaries[-1]
    assert summary.optimizer_runs == len(specs)
    n = summary.optimizer_runs
    RESULTS[name] = {
        "runs_per_s": n / summary.wall_s, "wall_s": summary.wall_s, "startup_s": startup,
        "peak_rss_mib": mem.peak_rss / 2**20, "peak_pss_mib": mem.peak_pss / 2**20, "failures": summary.failures,
        "driver_cpu_ms_per_run": 1e3 * cpu["driver"] / n, "worker_cpu_ms_per_run": 1e3 * cpu["workers"] / n,
        "driver_maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "load_average_1min": os.getloadavg()[0],
    }
    if name == "process-2" and "process-1" in RESULTS:
        RESULTS[name]["speedup_1_to_2"] = RESULTS[name]["runs_per_s"] / RESULTS["process-1"]["runs_per_s"]
    benchmark.extra_info.update(RESULTS[name])


SCALING_CHUNKS = int(os.environ.get("HARNESS_BENCH_CHUNKS", "4"))


def test_experience_scaling_1_to_2_alternating(benchmark, specs):
    """The 1 -> 2 worker ratio with both pools warm and the runs cut into chunks built in turn
    (1, 2, 2, 1, 1, 2, ...) into fresh stores, so both pools see the same share of whatever else
    the machine is doing (issue 19 item 3: >= 1.8x). Each chunk is a complete build_experience."""
    from harness.executors import make_executor
    from harness.experience import build_experience
    from harness.store import Store

    chunks = [specs[i::SCALING_CHUNKS] for i in range(SCALING_CHUNKS)]
    wall = {1: 0.0, 2: 0.0}
    driver_cpu = {1: 0.0, 2: 0.0}
    worker_cpu = {1: 0.0, 2: 0.0}
    loads = []
    with make_executor("process", workers=1) as ex1, make_executor("process", workers=2) as ex2:
        pools = {1: ex1, 2: ex2}
        for w, ex in pools.items():  # warm every worker outside the clock (see above)
            with tempfile.TemporaryDirectory() as warm, Store.open(warm) as store:
                build_experience(specs[-8 * w:], store, ex, progress=False)

        def run():
            for i, chunk in enumerate(chunks):
                for w in ((1, 2) if i % 4 in (0, 3) else (2, 1)):
                    with tempfile.TemporaryDirectory() as d, Store.open(d) as store:
                        driver0, workers0 = _cpu_self(), _cpu_children()
                        _, summary = build_experience(chunk, store, pools[w], progress=False)
                        driver_cpu[w] += _cpu_self() - driver0
                        worker_cpu[w] += _cpu_children() - workers0
                    assert summary.optimizer_runs == len(chunk)
                    wall[w] += summary.wall_s
                    loads.append(os.getloadavg()[0])

        benchmark.pedantic(run, rounds=1, iterations=1)
    n = len(specs)
    info = {
        "runs_per_s_1": n / wall[1], "runs_per_s_2": n / wall[2], "speedup_1_to_2": wall[1] / wall[2],
        "driver_cpu_ms_per_run_1": 1e3 * driver_cpu[1] / n, "driver_cpu_ms_per_run_2": 1e3 * driver_cpu[2] / n,
        "worker_cpu_ms_per_run_1": 1e3 * worker_cpu[1] / n, "worker_cpu_ms_per_run_2": 1e3 * worker_cpu[2] / n,
        "load_average_1min": max(loads), "chunks": SCALING_CHUNKS,
    }
    benchmark.extra_info.update(info)
    print(f"\n  alternating {SCALING_CHUNKS} chunks: 1 worker {info['runs_per_s_1']:.1f} runs/s, 2 workers "
          f"{info['runs_per_s_2']:.1f} runs/s: {info['speedup_1_to_2']:.2f}x; driver CPU/run "
          f"{info['driver_cpu_ms_per_run_1']:.2f} / {info['driver_cpu_ms_per_run_2']:.2f} ms, workers "
          f"{info['worker_cpu_ms_per_run_1']:.1f} / {info['worker_cpu_ms_per_run_2']:.1f} ms; load up to "
          f"{max(loads):.1f}")
