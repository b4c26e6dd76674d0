"""The harness's own processes freeze what they imported out of the cyclic collector's scans
(harness/collector.py): after an import, not otherwise; in the `harness` command's process, in a
process-pool worker after its tasks; never in a program that imports harness as a library."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
import textwrap

from harness import collector
from harness.executors import make_executor
from tests.helpers import REPO


def frozen_after_import(_item=None) -> tuple[int, int]:
    """This process's frozen-object count, then again after importing a module it had not imported."""
    before = gc.get_freeze_count()
    import xml.dom.minidom  # noqa: F401 - a stdlib module no harness code imports
    return before, gc.get_freeze_count()


def _fresh(script: str, env_extra: dict | None = None) -> str:
    env = {**os.environ, **(env_extra or {})}
    got = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                         cwd=REPO, env=env, check=True, timeout=120)
    return got.stdout.split()[-1]


def test_freezes_after_an_import_only_when_managed(monkeypatch):
    monkeypatch.setattr(collector, "_managed", False)
    monkeypatch.setattr(collector, "_modules_when_frozen", -1)
    assert not collector.freeze_imports()  # a library caller's process: untouched
    monkeypatch.delenv("HARNESS_FREEZE_IMPORTS", raising=False)
    assert collector.manage()
    try:
        assert collector.freeze_imports() and gc.get_freeze_count() > 0
        assert not collector.freeze_imports()  # nothing imported since
        monkeypatch.setitem(sys.modules, "harness_test_collector_fake", object())
        assert collector.freeze_imports()
    finally:
        gc.unfreeze()  # the test process goes on collecting as before


def test_switched_off_by_the_environment(monkeypatch):
    monkeypatch.setenv("HARNESS_FREEZE_IMPORTS", "0")
    monkeypatch.setattr(collector, "_modules_when_frozen", -1)
    try:
        assert not collector.manage()
        assert not collector.freeze_imports()
    finally:
        monkeypatch.setattr(collector, "_managed", False)


def test_a_worker_freezes_after_a_task_that_imported():
    with make_executor("process", workers=1) as ex:
        # the first task imports: the worker freezes after it, so the second finds frozen objects
        [(_, first), (_, second)] = list(ex.run(frozen_after_import, [0, 1], window=1))
    assert second[0] > 0
    assert first[0] <= second[0]


def test_the_harness_command_freezes_and_a_library_does_not():
    command = """
        import gc, sys
        import harness.cli
        from harness.pipeline import freeze_imports
        sys.argv = ["harness", "list"]
        def measured(*args, **kwargs):
            freeze_imports()  # what a stage boundary of `harness run` does
            print(gc.get_freeze_count())
            sys.stdout.flush()
        harness.cli.cli = measured
        harness.cli.main()
    """
    assert int(_fresh(command)) > 0
    assert int(_fresh(command, {"HARNESS_FREEZE_IMPORTS": "0"})) == 0
    library = """
        import gc
        import harness.pipeline, harness.executors
        harness.pipeline.freeze_imports()
        print(gc.get_freeze_count())
    """
    assert int(_fresh(library)) == 0
