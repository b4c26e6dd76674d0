"""Fixtures that install the test-only plugin distribution in ``site/`` for one test.

``site/`` holds a module and a ``.dist-info`` with a real ``harness`` entry point, so the fake
optimizer is discovered exactly like a third-party plugin, in this process and in every worker
(``PYTHONPATH`` is inherited by spawned pool workers, dask workers and CLI subprocesses).
Import the fixtures into a conftest: ``from fake_env import fake_plugins  # noqa: F401``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pytest

SITE = Path(__file__).resolve().with_name("site")


@dataclass
class FakeEnv:
    plugins: object          # the refreshed PluginManager (fake_optimizer registered)
    call_log: Path           # one line per FakeOptimizer.solve call, from any process
    state_dir: Path
    env: dict                # environment for subprocesses

    def calls(self) -> int:
        return len(self.call_log.read_text().splitlines()) if self.call_log.exists() else 0

    def reset_calls(self) -> None:
        self.call_log.unlink(missing_ok=True)


@pytest.fixture
def fake_site(monkeypatch):
    """Only make ``harness_test_fakes`` importable here and in child processes."""
    monkeypatch.syspath_prepend(str(SITE))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(SITE), os.environ.get("PYTHONPATH", "")) if p))
    return SITE


@pytest.fixture
def fake_plugins(monkeypatch, tmp_path):
    from harness.plugins import get_plugin_manager

    monkeypatch.syspath_prepend(str(SITE))
    pythonpath = os.pathsep.join(p for p in (str(SITE), os.environ.get("PYTHONPATH", "")) if p)
    monkeypatch.setenv("PYTHONPATH", pythonpath)
    call_log = tmp_path / "fake-calls.log"
    state = tmp_path / "fake-state"
    state.mkdir()
    monkeypatch.setenv("HARNESS_FAKE_CALL_LOG", str(call_log))
    monkeypatch.setenv("HARNESS_FAKE_STATE_DIR", str(state))
    env = {"PYTHONPATH": pythonpath, "HARNESS_FAKE_CALL_LOG": str(call_log),
           "HARNESS_FAKE_STATE_DIR": str(state)}
    pm = get_plugin_manager(refresh=True)
    assert "fake_optimizer" in pm.names("optimizers"), pm.describe()["plugins"]
    yield FakeEnv(pm, call_log, state, env)
    monkeypatch.undo()
    get_plugin_manager(refresh=True)
