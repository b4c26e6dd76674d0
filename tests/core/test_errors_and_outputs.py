"""One error family with its exit codes (issue 17 item 6) and output files with the umask (issue 16
item 7)."""

from __future__ import annotations

import os
import stat
import sys

import pytest

from harness import errors
from harness.errors import EXIT_BAD_INPUT, BadInputError, ExecutorError, HarnessError


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_outputs_get_the_mode_of_the_umask_and_are_still_written_atomically(tmp_path, mask, mode):
    from harness.report.write import _atomic_write

    old = os.umask(mask)
    try:
        _atomic_write(tmp_path / "leaderboard.md", "# table\n")
        _atomic_write(tmp_path / "leaderboard.md", "# table, rewritten\n")  # replaces in place
    finally:
        os.umask(old)
    path = tmp_path / "leaderboard.md"
    assert stat.S_IMODE(path.stat().st_mode) == mode
    assert path.read_text() == "# table, rewritten\n"
    assert [p.name for p in tmp_path.iterdir()] == ["leaderboard.md"]  # no temp file left behind


def test_an_executor_that_cannot_start_is_bad_input_exit_2(monkeypatch):
    from harness.executors import make_executor

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if dask[distributed] were not installed
    with pytest.raises(ExecutorError, match=r"pip install 'goalset-harness\[dask\]'") as info:
        make_executor("dask", workers=1)
    assert isinstance(info.value, HarnessError) and info.value.exit_code == EXIT_BAD_INPUT


def test_compare_input_errors_are_the_harness_bad_input_error():
    from harness.report.compare import InputError

    assert InputError is BadInputError


def test_every_error_class_maps_to_a_declared_exit_code():
    codes = {errors.EXIT_OK, errors.EXIT_REGRESSION, errors.EXIT_BAD_INPUT, errors.EXIT_FAILED,
             errors.EXIT_INTERRUPTED}
    classes = [c for c in vars(errors).values() if isinstance(c, type) and issubclass(c, Exception)]
    assert all(issubclass(c, HarnessError) for c in classes)
    assert all(c.exit_code in codes for c in classes)
    assert not hasattr(errors, "RunsFailedError")  # exit 3 is the run's result, not an exception


def test_exit_3_names_each_failed_method_and_counts_runs_only_when_some_failed():
    from harness.cli import _failure_lines

    board = {"experiments": [{"name": "main", "rows": [
        {"method": "svm", "variant": "vanilla", "error": "Traceback ...\nKeyError: 'cost'"},
        {"method": "random", "variant": None}]}], "dataset": {"failures": {}}}
    (line,) = _failure_lines(board)
    assert line == "exit 3: method svm (vanilla) failed in experiment 'main': KeyError: 'cost'; its row has no scores"
    board["experiments"][0]["rows"].pop(0)
    board["dataset"]["failures"] = {"diverged": 2, "timeout": 1}
    (line,) = _failure_lines(board)
    assert line == "exit 3: 3 optimizer runs failed (diverged 2, timeout 1; see runs.csv, column status)"
    assert "method" not in line
