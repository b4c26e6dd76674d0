"""No silent wait (issue 19 item 4): progress of the goal sets, the methods' fits and the renders,
the kernel warm-up's message, and pybullet's banner kept off stdout."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap
import time

import pytest

from harness.executors import Counting, make_executor
from harness.progress import StageProgress, Waiting, advance, current_stage
from harness.warmup import MESSAGE, KernelWarmUp

from tests.conftest import REPO


def _double(x):
    return 2 * x


def test_a_stage_counts_what_its_executor_returns_and_what_code_deep_inside_advances():
    out = io.StringIO()
    with StageProgress("goal sets", unit="situations", stream=out, interval_s=0) as progress:
        with make_executor("serial") as ex:
            assert sorted(r for _, r in Counting(ex, progress).run(_double, range(5))) == [0, 2, 4, 6, 8]
        with current_stage(progress):
            advance(2, "two more")
    advance(7)  # no current stage: nothing happens
    lines = out.getvalue().splitlines()
    assert lines[-2].startswith("goal sets: 7 situations (two more)")
    assert lines[-1].startswith("goal sets: 7 situations;") and progress.count == 7


def test_a_stage_with_nothing_to_do_says_nothing():
    out = io.StringIO()
    with StageProgress("goal sets", stream=out, interval_s=0):
        pass
    assert out.getvalue() == ""


def test_a_short_wait_is_silent_and_a_long_one_says_what_it_waits_for():
    out = io.StringIO()
    with Waiting("kernels", "compiling", after_s=5.0, stream=out):
        time.sleep(0.05)
    assert out.getvalue() == ""
    with Waiting("kernels", "compiling", after_s=0.05, interval_s=0.1, stream=out):
        time.sleep(0.4)
    lines = out.getvalue().splitlines()
    assert lines[0] == "kernels: compiling" and lines[-1].startswith("kernels: done after")


_SLOW_PLUGIN = """
    import os, time
    from harness import hookimpl
    from harness.api import Optimizer

    class SlowWarmUp(Optimizer):
        def __init__(self):
            pass

        @staticmethod
        def warm_up(robot_name):
            time.sleep(float(os.environ["LEAN_FAKE_SLEEP"]))
            with open(os.environ["LEAN_FAKE_MARKER"], "w") as f:
                f.write(f"{os.getpid()} {robot_name}")

    @hookimpl
    def harness_register_optimizers(register):
        register("slow_warm_up", SlowWarmUp)
"""


@pytest.fixture
def slow_plugin(tmp_path, monkeypatch):
    (tmp_path / "lean_fake_slow.py").write_text(textwrap.dedent(_SLOW_PLUGIN))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    marker = tmp_path / "warmed"
    monkeypatch.setenv("LEAN_FAKE_MARKER", str(marker))
    return marker


class _Spec:
    def __init__(self, key):
        self.key = key


def test_the_warm_up_runs_once_in_a_background_process_and_the_wait_is_announced(slow_plugin, monkeypatch, capsys):
    monkeypatch.setenv("LEAN_FAKE_SLEEP", "3")
    warm = KernelWarmUp("slow_warm_up", "test:lean_fake_slow", "panda").start()
    warm.before_runs([_Spec("a")], store=set(), fresh=False)  # a run to compute: wait for the kernels
    pid, robot = slow_plugin.read_text().split()
    assert int(pid) != os.getpid() and robot == "panda"
    err = capsys.readouterr().err
    assert err.count(MESSAGE) == 1 and "kernels: done after" in err


def test_the_warm_up_is_ended_when_every_run_is_cached(slow_plugin, monkeypatch, capsys):
    monkeypatch.setenv("LEAN_FAKE_SLEEP", "30")
    warm = KernelWarmUp("slow_warm_up", "test:lean_fake_slow", "panda").start()
    t0 = time.monotonic()
    warm.before_runs([_Spec("a")], store={"a"}, fresh=False)
    assert time.monotonic() - t0 < 10 and not slow_plugin.exists()
    assert MESSAGE not in capsys.readouterr().err


def test_pybullet_s_banner_stays_off_stdout():
    out = subprocess.run([sys.executable, "-c", "from harness.quiet import import_pybullet_quietly as q; "
                          "p = q(); print('ok', p.isNumpyEnabled() in (0, 1))"],
                         capture_output=True, text=True, cwd=REPO, timeout=120, check=True)
    assert out.stdout == "ok True\n" and "pybullet build time" not in out.stderr
