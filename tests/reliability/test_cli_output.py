"""Output without a terminal (issue 10 case 8): ``harness run`` under a pipe writes plain lines (no
``\\r`` redraws, no ANSI escapes), and every ``--json`` output is valid JSON on stdout while
plugins warn, log and print to stderr as they import and register.

``sites/noisy`` is a real plugin distribution that does all of that; ``PYTHONWARNINGS=always``
additionally shows every warning any imported module raises. The pybullet banner ("pybullet build
time: ...") is printed on stderr by every pybullet the project allows (>= 3.2.5), so it cannot reach
a JSON stdout; the render test pins that down for the command that imports pybullet.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fake_env import SITE

pytestmark = pytest.mark.slow  # a tiny `harness run` and a few CLI processes (about 5 s each)

NOISY_SITE = Path(__file__).resolve().parent / "sites" / "noisy"
NOISE = ("warning: noisy_plugin: a UserWarning at import", "noisy_plugin: a logging warning at import",
         "noisy_plugin: a message on stderr at import", "warning: noisy_plugin: a RuntimeWarning while registering")
# variables that ask for colour or a terminal even on a pipe: the test is about the default
TERMINAL_VARS = ("FORCE_COLOR", "CLICOLOR_FORCE", "PY_COLORS", "TTY_COMPATIBLE", "TTY_INTERACTIVE")
SUITE = """\
name: no-terminal
robot: panda
task: {goal_set: {yaw_samples: 4}}
optimizer: {plugin: fake_optimizer, params: {delay_s: 0.05}}
splits:
  train: {count: 3, seed: 101}
  test: {count: 2, seed: 303}
experiments: [{name: main, train: train, test: test}]
methods: [{learner: random}, {learner: oracle}, {learner: linear_regression, variants: [vanilla]}]
report: {bootstrap: 50}
"""


def _harness(tmp: Path, *args) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in TERMINAL_VARS}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(SITE), str(NOISY_SITE), env.get("PYTHONPATH", "")) if p)
    env["PYTHONWARNINGS"] = "always"
    env["HARNESS_CACHE"] = str(tmp / "cache")  # inspect's goal-set cache; run gets --cache too
    return subprocess.run([sys.executable, "-m", "harness", *map(str, args)], env=env, cwd=tmp,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=600, check=False)


@pytest.fixture(scope="module")
def piped_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("piped")
    suite = tmp / "suite.yaml"
    suite.write_text(SUITE)
    proc = _harness(tmp, "run", suite, "--out", tmp / "out", "--cache", tmp / "cache", "--workers", "2")
    return tmp, suite, proc


def test_harness_run_without_a_terminal_writes_plain_lines_and_no_progress_bar(piped_run):
    _, _, proc = piped_run
    assert proc.returncode == 0, proc.stderr
    for stream in (proc.stdout, proc.stderr):
        assert "\r" not in stream  # nothing redraws a line
        assert "\x1b" not in stream  # no ANSI colour or cursor control
    summaries = [ln for ln in proc.stderr.splitlines() if ln.startswith("experience: ")]
    assert len(summaries) == 1 and "computed" in summaries[0], proc.stderr  # one plain summary line
    assert all(text in proc.stderr for text in NOISE)  # the plugin's noise went to stderr...
    assert "noisy_plugin" not in proc.stdout and "pybullet build time" not in proc.stdout  # ...not stdout


@pytest.mark.parametrize("command", ["list", "inspect", "inspect-situation", "compare"])
def test_json_outputs_stay_valid_json_while_plugins_warn(piped_run, command):
    tmp, suite, _ = piped_run
    args = {
        "list": ["list", "--json"],
        "inspect": ["inspect", suite, "--json"],
        "inspect-situation": ["inspect", suite, "--split", "test", "--situation", "1", "--json"],
        "compare": ["compare", tmp / "out" / "leaderboard.json", tmp / "worse.json", "--format", "json"],
    }[command]
    if command == "compare":  # a regression, so the JSON comes with exit 1
        board = json.loads((tmp / "out" / "leaderboard.json").read_text())
        for row in board["experiments"][0]["rows"]:
            row["loss_over_min_pct"]["mean"] += 50.0
        (tmp / "worse.json").write_text(json.dumps(board))
    proc = _harness(tmp, *args)
    assert proc.returncode == (1 if command == "compare" else 0), proc.stderr
    doc = json.loads(proc.stdout)  # the whole of stdout, nothing else mixed in
    if command == "list":
        assert all(text in proc.stderr for text in NOISE)
        assert {p["name"]: p["status"] for p in doc["plugins"]}["noisy_plugin"] == "ok"
    elif command == "inspect":
        assert set(doc["splits"]) == {"train", "test"}
    elif command == "inspect-situation":
        assert doc["split"] == "test" and doc["index"] == 1 and doc["goals"]
    else:
        assert doc["regressed"] is True and doc["worse"]


def test_render_prints_only_its_own_line_on_stdout(piped_run):
    """The one command that imports pybullet outside a run: its banner stays on stderr."""
    tmp, suite, _ = piped_run
    proc = _harness(tmp, "render", suite, "--split", "test", "--situation", "0", "--out", tmp / "pic.png")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [proc.stdout.strip()] and proc.stdout.startswith(f"wrote {tmp / 'pic.png'}")
    assert "pybullet build time" not in proc.stdout and "\x1b" not in proc.stdout + proc.stderr
    assert (tmp / "pic.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
