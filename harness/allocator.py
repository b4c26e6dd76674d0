"""The C allocator's settings of the harness's own processes: freed memory is kept for reuse.

glibc's ``malloc`` serves a block above its mmap threshold (128 KiB, raised on the fly up to
32 MiB) with a fresh ``mmap`` and returns it to the system when freed, and hands the top of its
heap back whenever more than the trim threshold of it is free. Every page of memory that comes back
from the system is mapped and zeroed on first touch: one page fault per 4 KiB. The Gaussian
process's fits compute kernel matrices of 1,440 x 1,440 (16.6 MB) several at a time, the
optimizer's and the features' arrays come and go by the thousand, and so fig9_main took 3.0
million minor page faults and 9-10 s of system time (a tenth of its CPU) mostly to re-map memory
it had just freed (perf, ``-e page-faults``: the GP's ``exp``, ``squareform`` and products).

:func:`keep_freed_memory` raises both thresholds far above any block the harness allocates, so a
freed block stays in the process and the next one of its size reuses it: 0.5 million faults,
5.4-5.6 s of system time against 9.3-9.4 s, the methods stage 10 % faster (docs/performance.md,
ninth round). It changes where arrays live, not what is computed with them: fig9_main's
leaderboard, choices and runs are identical bit for bit with and without it. The price is that a
process keeps its peak heap until it ends: fig9_main's peak RSS was 610-643 MB with it (6e4c075
to e11b8c7) against 610-613 MB without (665a8b5).

Only the harness's own processes call it (the ``harness`` command, its process-pool workers, its
compile processes): a program that imports :mod:`harness` as a library keeps its allocator as it
was, and so does a dask worker, which is the cluster's process, not the harness's. The render
process (:mod:`harness.offload`) does not either: pybullet's renderer gains nothing from it, and
the quickstart's picture process then peaked at 832 MB against 763 MB.
``HARNESS_KEEP_FREED_MEMORY=0`` in the environment leaves glibc's defaults everywhere. Elsewhere
than glibc (macOS, musl) it does nothing.
"""

from __future__ import annotations

import ctypes
import os
import sys

# mallopt parameters (glibc's malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3

# Above every block the harness allocates (the GP's n x n matrices at max_samples = 1,500 are
# 18 MB): 256 MiB. Heap kept free before any is returned: 512 MiB.
MMAP_THRESHOLD = 256 << 20
TRIM_THRESHOLD = 512 << 20

ENV_SWITCH = "HARNESS_KEEP_FREED_MEMORY"


def keep_freed_memory() -> bool:
    """Set this process's glibc mmap and trim thresholds (module docstring); whether they were set.

    Idempotent and cheap; a no-op (``False``) without glibc or with ``HARNESS_KEEP_FREED_MEMORY=0``.
    """
    if os.environ.get(ENV_SWITCH, "1").strip() == "0" or not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library the interpreter runs on
    except (OSError, AttributeError):  # a C library without mallopt: its defaults stand
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # mallopt returns 1 on success; a glibc that refuses a value keeps its own
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) & bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
