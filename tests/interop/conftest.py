"""One real `harness run scenarios/smoke.yaml` shared by the interop tests (about 30 s on 2 cores)."""

from __future__ import annotations

import pytest

from tests.helpers import REPO, run_harness


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """``(run directory, cache directory)`` of one serial smoke run."""
    root = tmp_path_factory.mktemp("interop-smoke")
    out, cache = root / "out", root / "cache"
    result = run_harness("run", REPO / "scenarios" / "smoke.yaml", "--out", out, "--cache", cache,
                         "--executor", "serial", timeout=900)
    # exit 3: some optimizer run failed (e.g. ended in collision); everything is still written
    assert result.returncode in (0, 3), result.stderr[-3000:]
    return out, cache
