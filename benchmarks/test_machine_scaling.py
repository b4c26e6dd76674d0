"""The machine's own ceiling for 1 → 2 worker scaling (issue 19 items 3 and 6).

Two workloads that share nothing — no pipes, no store, no Python objects — run in one process,
then in two processes at once; each records its *CPU* time per call. On two independent cores the
per-call CPU time stays the same and the speed-up is 2×; when it rises with two processes busy
(hyper-thread siblings on the host, a shared frequency budget, a noisy neighbour) the speed-up any
parallel harness can reach here is ``2 × t1 / t2``. The harness's own scaling
(``benchmarks/test_experience_throughput.py``, ``benchmarks/test_methods_stage_bench.py``) is read
against this figure.

* ``python``: a pure-Python loop (the interpreter's dispatch, like the harness's driver code);
* ``small_numpy``: 8 × 8 matrix products and norms in a loop (cache-resident floating point, like
  one CHOMP iteration's kinematics).

Run with ``python -m pytest benchmarks/test_machine_scaling.py -s``; never asserted.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

import pytest

REPEATS = int(os.environ.get("HARNESS_BENCH_REPEATS", "5"))


def python_work() -> float:
    t0 = time.process_time()
    total = 0
    for i in range(3_000_000):
        total += i * i % 7
    return time.process_time() - t0


def small_numpy_work() -> float:
    import numpy as np

    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((8, 8)), rng.standard_normal((8, 8))
    t0 = time.process_time()
    for _ in range(60_000):
        a = a @ b
        a /= np.linalg.norm(a)
    return time.process_time() - t0


def _one_thread() -> None:
    """One BLAS/OpenMP thread, as the harness's workers run (harness.executors)."""
    from harness.executors import single_thread_environment

    single_thread_environment()


def _median(xs: list[float]) -> float:
    xs = sorted(xs)
    return xs[len(xs) // 2]


@pytest.mark.parametrize("work", [python_work, small_numpy_work], ids=["python", "small_numpy"])
def test_cpu_time_per_call_with_one_and_two_processes_busy(benchmark, work):
    """The benchmark times a round of two calls at once; ``extra_info`` holds the CPU figures."""
    with ProcessPoolExecutor(max_workers=2, initializer=_one_thread) as pool:
        pool.submit(work).result()  # imports and first-touch outside the figures
        one = [pool.submit(work).result() for _ in range(REPEATS)]  # one process busy at a time
        two: list[float] = []

        def both_at_once() -> None:
            futures = [pool.submit(work) for _ in range(2)]
            two.extend(f.result() for f in futures)

        benchmark.pedantic(both_at_once, rounds=REPEATS, iterations=1)
    t1, t2 = _median(one), _median(two)
    ceiling = 2.0 * t1 / t2
    benchmark.extra_info.update(cpu_per_call_one_busy_s=t1, cpu_per_call_two_busy_s=t2,
                                ceiling_1_to_2=round(ceiling, 2), load_1min=os.getloadavg()[0])
    print(f"\n{work.__name__}: CPU per call {t1 * 1e3:.0f} ms with one process busy, {t2 * 1e3:.0f} ms with two "
          f"(+{100 * (t2 / t1 - 1):.0f} %): this machine's 1 -> 2 ceiling {ceiling:.2f}x "
          f"(load {os.getloadavg()[0]:.1f})")
