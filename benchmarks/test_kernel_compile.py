"""First touch of the optimizer's numba kernels on a fresh checkout (issue 19 item 4), into an
empty ``NUMBA_CACHE_DIR`` each time.

* reference: every worker compiles on its first run, all at once (two workers, as before);
* fast path (``harness/warmup.py``): one background process compiles, then the two workers load
  the kernels from the cache.

Both are timed from the first process start to the last worker being ready; the CPU seconds of
all processes are recorded too. Run with
``python -m pytest benchmarks/test_kernel_compile.py --benchmark-only -s``.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

from benchmarks.proc_timing import python, run_concurrently

WARM_UP = python("from harness_plugins.optimizers.chomp import warm_up; warm_up('panda')")
WORKERS = 2


def _first_touch(how: str):
    cache = tempfile.mkdtemp(prefix="harness-numba-")
    env = {"NUMBA_CACHE_DIR": cache, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    try:
        if how == "reference-every-worker-compiles":
            return [run_concurrently([WARM_UP] * WORKERS, env)]
        return [run_concurrently([WARM_UP], env), run_concurrently([WARM_UP] * WORKERS, env)]
    finally:
        shutil.rmtree(cache, ignore_errors=True)


@pytest.mark.parametrize("how", ["reference-every-worker-compiles", "compile-once-then-load"])
def test_first_touch_of_the_kernels(benchmark, how):
    phases = benchmark.pedantic(lambda: _first_touch(how), rounds=1, iterations=1)
    benchmark.extra_info.update({
        "wall_s": sum(p.wall_s for p in phases), "cpu_s": sum(p.cpu_s for p in phases),
        "phases_wall_s": [round(p.wall_s, 2) for p in phases], "load_average_1min": os.getloadavg()[0],
    })
