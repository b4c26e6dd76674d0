"""The ``harness`` command leaves without the interpreter's teardown (harness.cli.main): the exit
code, everything written to the streams and the atexit handlers are those of a normal exit."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from tests.helpers import REPO, run_harness, write_suite


def _harness_in_process(tmp_path, argv: list[str], before: str = "") -> subprocess.CompletedProcess:
    """``harness ARGV`` through harness.cli.main in a fresh interpreter, with an atexit handler
    (registered first, so run last) that appends to a file, and ``before`` run first."""
    script = textwrap.dedent(f"""
        import atexit, sys, threading, time
        atexit.register(lambda: (open({str(tmp_path / 'atexit')!r}, "a").write("ran\\n"),
                                 print("said at exit")))  # left in stdout's buffer
        {before}
        sys.argv = ["harness", *{argv!r}]
        from harness.cli import main
        main()
    """)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # a pipe buffers, as it usually does
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO, env=env, check=False,
                          timeout=120)


def test_a_command_keeps_its_exit_code_its_output_and_the_atexit_handlers(tmp_path):
    ok = _harness_in_process(tmp_path, ["validate", "scenarios/quickstart.yaml"])
    assert ok.returncode == 0, ok.stderr
    assert "quickstart" in ok.stdout + ok.stderr
    broken = write_suite(tmp_path, "name: broken\nsplits: [\n")
    bad = _harness_in_process(tmp_path, ["validate", str(broken)])
    assert bad.returncode == 2
    assert "error:" in bad.stderr and "suite.yaml:3" in bad.stderr  # the file and line, in full
    assert (tmp_path / "atexit").read_text() == "ran\nran\n"


def test_lots_of_buffered_output_reaches_a_pipe_in_full(tmp_path):
    # `harness list` writes a table to stdout; piped, it is block-buffered until the exit flushes it
    got = _harness_in_process(tmp_path, ["list"])
    reference = run_harness("list")
    assert got.returncode == reference.returncode == 0
    assert got.stdout == reference.stdout + "said at exit\n" and got.stdout.count("\n") > 10


def test_a_thread_still_running_is_waited_for_by_a_normal_exit(tmp_path):
    """A non-daemon thread left by a plugin finishes its work: os._exit would cut it off."""
    marker = tmp_path / "thread-finished"
    before = (f"threading.Thread(target=lambda: (time.sleep(1.0), open({str(marker)!r}, 'w').write('done')))"
              ".start()")
    got = _harness_in_process(tmp_path, ["validate", "scenarios/quickstart.yaml"], before=before)
    assert got.returncode == 0, got.stderr
    assert marker.read_text() == "done"


def test_the_interpreters_teardown_is_skipped(tmp_path):
    """What a normal exit would do after the atexit handlers (freeing every module's objects, here
    one whose finaliser leaves a mark) does not happen: that teardown is what the exit saves."""
    marker = tmp_path / "finalised"
    before = textwrap.dedent(f"""
        class Mark:
            def __del__(self, _open=open, _path={str(marker)!r}):  # builtins may be gone by then
                _open(_path, "w").write("teardown")
        kept = Mark()
    """).replace("\n", "\n        ")
    got = _harness_in_process(tmp_path, ["validate", "scenarios/quickstart.yaml"], before=before)
    assert got.returncode == 0, got.stderr
    assert (tmp_path / "atexit").read_text() == "ran\n"
    assert not marker.exists()
