"""First touch of the optimizer's numba kernels on a fresh checkout (issue 19 item 4), into an
empty ``NUMBA_CACHE_DIR`` each time.

* reference: every worker compiles on its first run, all at once (two workers, as before);
* one process: one background process compiles everything (``warm_up(robot)``), then the two
  workers load the kernels from the cache (the previous fast path);
* fast path (``harness/warmup.py``): the warm-up's parts compile side by side, one process each
  (``Chomp.warm_up_parts``, as many processes as cores), then the two workers load the kernels.

All are timed from the first process start to the last worker being ready; the CPU seconds of
all processes are recorded too, and for the compiling processes the CPU seconds each kernel's
compile took (``kernels_cpu_s``: numba's compile events, a callee's time not counted in its
caller's; ``compiled_by_workers``: what the workers still compiled, empty when the warm-up
covered everything). Run with
``python -m pytest benchmarks/test_kernel_compile.py --benchmark-only -s``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile

import pytest

from benchmarks.proc_timing import python, run_concurrently

# numba's compile events, per dispatcher: CPU seconds with the nested compiles of callees taken out
_RECORD = """
import atexit, json, time
from numba.core import event
_stack, _own = [], {}
class _Listener(event.Listener):
    def on_start(self, ev):
        _stack.append([ev.data["dispatcher"].py_func.__qualname__, time.process_time(), 0.0])
    def on_end(self, ev):
        name, t0, nested = _stack.pop()
        took = time.process_time() - t0
        _own[name] = _own.get(name, 0.0) + took - nested
        if _stack:
            _stack[-1][2] += took
event.register("numba:compile", _Listener())
atexit.register(lambda: print("KERNELS " + json.dumps(_own)))
"""
WARM_UP = python(_RECORD + "from harness_plugins.optimizers.chomp import warm_up; warm_up('panda')")
WORKERS = 2
OPTIMIZER = ("goalset_chomp", "goalset-harness:harness_plugins.optimizers.goalset_chomp")


def _side_by_side() -> list[list[str]]:
    """What :meth:`harness.warmup.KernelWarmUp.start` runs, one command per process (its
    :func:`~harness.warmup._compile` with the parts :func:`~harness.warmup.warm_up_parts` deals
    it), so that each one's compile events can be recorded."""
    from harness.warmup import _factory, warm_up_parts

    return [python(_RECORD + f"from harness.warmup import _compile; _compile(*{OPTIMIZER!r}, 'panda', {parts!r}, True)")
            for parts in warm_up_parts(_factory(*OPTIMIZER))]


def _kernels(phases) -> dict:
    """Per-kernel compile CPU seconds summed over the processes' outputs."""
    total: dict[str, float] = {}
    for phase in phases:
        for out in phase.outputs:
            for line in out.splitlines():
                if line.startswith("KERNELS "):
                    for name, s in json.loads(line[8:]).items():
                        total[name] = total.get(name, 0.0) + s
    return {k: round(v, 2) for k, v in sorted(total.items(), key=lambda kv: -kv[1]) if v >= 0.05}


def _first_touch(how: str):
    cache = tempfile.mkdtemp(prefix="harness-numba-")
    env = {"NUMBA_CACHE_DIR": cache, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    try:
        if how == "reference-every-worker-compiles":
            return [run_concurrently([WARM_UP] * WORKERS, env)]
        first = [WARM_UP] if how == "one-process-compiles-then-load" else _side_by_side()
        return [run_concurrently(first, env), run_concurrently([WARM_UP] * WORKERS, env)]
    finally:
        shutil.rmtree(cache, ignore_errors=True)


@pytest.mark.parametrize("how", ["reference-every-worker-compiles", "one-process-compiles-then-load",
                                 "parts-compile-side-by-side-then-load"])
def test_first_touch_of_the_kernels(benchmark, how):
    phases = benchmark.pedantic(lambda: _first_touch(how), rounds=1, iterations=1)
    compiling = phases if how == "reference-every-worker-compiles" else phases[:1]
    benchmark.extra_info.update({
        "wall_s": sum(p.wall_s for p in phases), "cpu_s": sum(p.cpu_s for p in phases),
        "phases_wall_s": [round(p.wall_s, 2) for p in phases], "load_average_1min": os.getloadavg()[0],
        "kernels_cpu_s": _kernels(compiling),
        "compiled_by_workers": _kernels(phases[1:]) if len(phases) > 1 else None,
    })
