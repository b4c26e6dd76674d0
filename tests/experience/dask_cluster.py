"""A real dask cluster for tests and benchmarks: a scheduler and a worker process group started as
separate programs (``dask scheduler``, ``dask worker``) on 127.0.0.1, stopped afterwards."""

from __future__ import annotations

import contextlib
import importlib.util
import os
import socket
import subprocess
import sys
import time

import pytest

HAVE_DASK = importlib.util.find_spec("distributed") is not None
# marks of a test that needs the `dask` extra: skipped with the reason without it; `extra` lets
# .ci/run select these tests once it has installed the extras (`pytest -m extra`)
needs_dask = [pytest.mark.extra, pytest.mark.skipif(
    not HAVE_DASK, reason="dask[distributed] is not installed (pip install -e '.[dask]')")]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


@contextlib.contextmanager
def local_scheduler(n_workers: int = 2, env: dict | None = None, timeout_s: float = 180):
    """Yield ``tcp://127.0.0.1:PORT`` of a scheduler with ``n_workers`` single-threaded worker
    processes (one ``dask worker`` nanny group), all children of this process."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    child_env = {**os.environ, **(env or {})}
    common = {"env": child_env, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", str(port), "--no-dashboard"], **common)
    workers = None
    try:
        workers = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                    "--nworkers", str(n_workers), "--nthreads", "1", "--host", "127.0.0.1",
                                    "--no-dashboard"], **common)
        deadline = time.monotonic() + timeout_s
        while True:  # the scheduler needs a moment before it accepts connections
            try:
                with Client(address, timeout="5s") as client:
                    client.wait_for_workers(n_workers, timeout=max(1.0, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline or scheduler.poll() is not None:
                    raise
                time.sleep(0.5)
        yield address
    finally:
        if workers is not None:
            _stop(workers)
        _stop(scheduler)
