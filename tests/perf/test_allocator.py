"""The harness's own processes keep freed memory for reuse (harness/allocator.py): a second round
of large temporary arrays, as every GP fit after the first computes, takes no fresh pages from the
system; a process that imports harness as a library keeps glibc's defaults."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from harness.executors import make_executor
from tests.helpers import REPO

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")

# four 16.6 MB matrices at once, as a GP fit's kernel evaluation holds (1,440 rows), then freed
ROUND = """
import resource
import numpy as np
def second_round_faults():
    X = np.random.default_rng(0).random((1440, 6))
    faults = []
    for _ in range(2):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        a = X @ X.T; b = np.exp(-a); c = a * b; d = c + 1.0
        del a, b, c, d
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    return faults[1]
"""


def second_round_faults(_item=None) -> int:
    """Minor page faults of the second of two rounds of the arrays above, in this process (an
    executor's item is ignored)."""
    namespace: dict = {}
    exec(ROUND, namespace)  # noqa: S102 - the same code the fresh interpreters below run
    return namespace["second_round_faults"]()


def _fresh(before: str, env_extra: dict | None = None) -> int:
    script = ROUND + textwrap.dedent(before) + "\nprint(second_round_faults())\n"
    env = {**os.environ, **(env_extra or {})}
    got = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO, env=env,
                         check=True, timeout=120)
    return int(got.stdout.split()[-1])


def _default_faults() -> int:
    """The second round's faults in a fresh interpreter with glibc's defaults: the yardstick (with
    4 KiB pages ~2,000 here; far fewer where transparent huge pages back every large block)."""
    faults = _fresh("")
    assert faults >= 20, "the second round should fault its freed blocks in again"
    return faults


def test_kept_memory_is_reused_and_the_defaults_are_not():
    default = _default_faults()
    # importing harness changes nothing: glibc's defaults hand the freed matrices back
    assert _fresh("import harness, harness.executors") * 10 > default
    kept = _fresh("from harness.allocator import keep_freed_memory; assert keep_freed_memory()")
    assert kept * 10 < default
    switched_off = "from harness.allocator import keep_freed_memory; assert not keep_freed_memory()"
    assert _fresh(switched_off, {"HARNESS_KEEP_FREED_MEMORY": "0"}) * 10 > default


def test_a_worker_process_keeps_freed_memory():
    default = _default_faults()
    with make_executor("process", workers=1) as ex:
        [(_, faults)] = list(ex.run(second_round_faults, [None]))
    assert isinstance(faults, int) and faults * 10 < default


def test_the_harness_command_keeps_freed_memory():
    """harness.cli.main sets the thresholds in the command's own process before the command runs."""
    before = """
        import sys
        from harness.cli import main
        import harness.cli
        sys.argv = ["harness", "list"]
        def measured(*args, **kwargs):
            print(second_round_faults())
            sys.stdout.flush()
        harness.cli.cli = measured
        main()
    """
    assert _fresh(before) * 10 < _default_faults()
