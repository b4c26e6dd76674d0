"""Wall time, CPU time and peak RSS of child processes (``os.wait4``), for the benchmarks that time
whole commands (``harness validate``, kernel compiles)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@dataclass
class Timed:
    wall_s: float
    cpu_s: float              # user + system of all the processes
    max_rss_mib: float        # the largest process's peak resident set
    outputs: list


def run_concurrently(commands: list[list[str]], env: dict | None = None) -> Timed:
    """Start every command at once, wait for all; raise if one fails."""
    t0 = time.monotonic()
    procs = [subprocess.Popen(cmd, cwd=REPO, env={**os.environ, **(env or {})}, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for cmd in commands]
    cpu, rss, outputs = 0.0, 0.0, []
    for proc in procs:
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        out, err = proc.stdout.read(), proc.stderr.read()
        if proc.returncode != 0:
            raise RuntimeError(f"{proc.args} exited {proc.returncode}:\n{err[-2000:]}")
        cpu += usage.ru_utime + usage.ru_stime
        rss = max(rss, usage.ru_maxrss / 1024)
        outputs.append(out)
    return Timed(time.monotonic() - t0, cpu, rss, outputs)


def python(code: str) -> list[str]:
    return [sys.executable, "-c", code]
