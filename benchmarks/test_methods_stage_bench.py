"""The methods stage through the run's executor (issue 19 item 3): every built-in learner and
baseline with its validation grid (135 grid points and final fits; 126 fits, since the neural
net's vanilla points share their data-efficient twins' fits) on a synthetic experiment of ``HARNESS_BENCH_SITUATIONS``
(default 20) training, validation and test situations of 12–16 goals and 6 features, through 1 and
2 process workers.

Workers are started and have imported the learners (scikit-learn, torch) before the clock starts,
as in a run, where the experience stage started them. The speed-up 1 → 2 workers is the ratio of
two medians from one session (``extra_info``); never asserted. The host's speed drifts between
the two blocks of rounds, so :func:`test_methods_stage_one_and_two_workers_alternated` times 1 and
2 workers in turn, both pools warm, and reports the median of the per-round ratios as well.

Run with ``python -m pytest benchmarks/test_methods_stage_bench.py --benchmark-only -s``.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import time

import pytest

from harness.api import learner_grid, learner_variants
from harness.checks import synthetic_goal_table
from harness.evaluation import MethodRun
from harness.executors import make_executor
from harness.methods_stage import evaluate_experiment
from harness.plugins import get_plugin_manager

ROUNDS = int(os.environ.get("HARNESS_BENCH_ROUNDS", "2"))
ALTERNATED_ROUNDS = int(os.environ.get("HARNESS_BENCH_ALTERNATED_ROUNDS", "4"))
N_SITUATIONS = int(os.environ.get("HARNESS_BENCH_SITUATIONS", "20"))
RESULTS: dict[str, float] = {}


class StoredLike:
    """A picklable ``trajectory(run_key)`` (the synthetic table's own is a closure), as the
    pipeline's :class:`~harness.store.StoredTrajectories` is."""

    def __init__(self, trajectories: dict):
        self.trajectories = trajectories

    def __call__(self, key: str):
        return self.trajectories[key]


def runner(situation_id: str, init) -> dict:
    """Stands in for the optimizer run from a nearest-neighbour trajectory (in the driver)."""
    return {"cost": 10.0 + len(situation_id) % 3, "collision_free": True, "status": "converged", "run_key": ""}


class Experiment:
    name, similarity, goal_counts = "main", None, (1, 2, 4, 8, 16)


@pytest.fixture(scope="module")
def experiment():
    def table(n, seed, split):
        t = synthetic_goal_table(n, goals=(12, 16), n_features=6, noise=0.3, seed=seed, split=split)
        keys = t.frame["run_key"].astype(str)
        return dataclasses.replace(t, trajectory=StoredLike({k: t.trajectory(k) for k in keys}))

    n = N_SITUATIONS
    train, validation, test = table(n, 1, "train"), table(n, 2, "validation"), table(n, 3, "test")
    registry = get_plugin_manager()
    methods = []
    for name in sorted(registry.names("learners")):
        factory = registry.get("learners", name).factory
        for variant in learner_variants(factory):
            methods.append((factory, MethodRun(name, variant, {}, learner_grid(factory, variant))))
    return train, validation, test, methods


def _run(experiment, executor):
    train, validation, test, methods = experiment
    return evaluate_experiment(Experiment, methods, train, validation, test, runner, seed=0, executor=executor)


@pytest.mark.parametrize("workers", [1, 2])
def test_methods_stage_process_workers(benchmark, experiment, workers):
    with make_executor("process", workers=workers) as ex:
        _run(experiment, ex)  # every worker has imported the learners before the clock starts
        result = benchmark.pedantic(_run, args=(experiment, ex), rounds=ROUNDS, iterations=1)
    assert all(m.error is None for m in result.methods), [m.error for m in result.methods if m.error]
    RESULTS[f"process-{workers}"] = benchmark.stats.stats.median
    benchmark.extra_info["load_1min"] = os.getloadavg()[0]
    if workers == 2 and "process-1" in RESULTS:
        ratio = RESULTS["process-1"] / RESULTS["process-2"]
        benchmark.extra_info["speedup_1_to_2_workers"] = round(ratio, 2)
        print(f"\nmethods stage ({len(experiment[3])} methods, {N_SITUATIONS} situations a split): 1 worker "
              f"{RESULTS['process-1']:.2f} s, 2 workers {RESULTS['process-2']:.2f} s: {ratio:.2f}x from 1 to 2 "
              f"(load {os.getloadavg()[0]:.1f})")


def test_methods_stage_one_and_two_workers_alternated(benchmark, experiment):
    """1 worker, then 2 workers, ``HARNESS_BENCH_ALTERNATED_ROUNDS`` times in turn (both pools
    started and warm before the clock starts), so that the host's drift hits both alike: the
    median of each and the median of the per-round speed-ups (``extra_info``); the benchmark's
    own timing is of the 2-worker rounds."""
    one, two = [], []
    with make_executor("process", workers=1) as ex1, make_executor("process", workers=2) as ex2:
        _run(experiment, ex1)
        _run(experiment, ex2)

        def alternate():
            t0 = time.perf_counter()
            _run(experiment, ex1)
            t1 = time.perf_counter()
            result = _run(experiment, ex2)
            one.append(t1 - t0)
            two.append(time.perf_counter() - t1)
            return result

        result = benchmark.pedantic(alternate, rounds=ALTERNATED_ROUNDS, iterations=1)
    assert all(m.error is None for m in result.methods), [m.error for m in result.methods if m.error]
    ratios = sorted(a / b for a, b in zip(one, two))
    median = statistics.median(ratios)
    benchmark.extra_info.update(one_worker_s=sorted(one), two_workers_s=sorted(two),
                                speedup_1_to_2_workers=round(median, 2), load_1min=os.getloadavg()[0])
    print(f"\nmethods stage, 1 and 2 workers alternated ({len(one)} rounds): 1 worker {statistics.median(one):.2f} s, "
          f"2 workers {statistics.median(two):.2f} s; per-round speed-ups {', '.join(f'{r:.2f}' for r in ratios)}, "
          f"median {median:.2f}x (load {os.getloadavg()[0]:.1f})")
