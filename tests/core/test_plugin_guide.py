"""docs/plugins.md is tested as it stands: its files are copied out of the page, installed as a
package into an isolated directory, and then its own tests, ``harness list``, ``validate`` and a
``run`` of its suite use the installed plugins (issue 16 item 4)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
GUIDE = REPO / "docs" / "plugins.md"

pytestmark = pytest.mark.slow  # a pip install and a few harness processes


def guide_files() -> dict[str, str]:
    """``<!-- file: NAME -->`` followed by a fenced block, for every such pair of the guide."""
    text = GUIDE.read_text()
    found = re.findall(r"<!-- file: (\S+) -->\n```[a-z]*\n(.*?)```", text, flags=re.S)
    return dict(found)


def test_the_guide_names_its_files():
    assert set(guide_files()) == {"pyproject.toml", "guide_plugins.py", "test_guide_plugins.py", "guide.yaml"}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    root = tmp_path_factory.mktemp("guide")
    files = guide_files()
    src = root / "src"
    src.mkdir()
    for name in ("pyproject.toml", "guide_plugins.py"):
        (src / name).write_text(files[name])
    target = root / "site"
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--target",
         str(target), str(src)], capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stderr
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(target), os.environ.get("PYTHONPATH")) if p)}
    return root, files, env


def _harness(env, cwd, *args):
    return subprocess.run([sys.executable, "-m", "harness", *map(str, args)], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def test_the_guides_own_tests_pass_against_the_installed_package(installed):
    root, files, env = installed
    tests = root / "author_tests"
    tests.mkdir()
    (tests / "test_guide_plugins.py").write_text(files["test_guide_plugins.py"])
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tests)],
                          env=env, cwd=tests, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "3 passed" in proc.stdout


def test_the_installed_plugins_are_listed_validated_and_run(installed):
    root, files, env = installed
    listing = json.loads(_harness(env, root, "list", "--json").stdout)
    origins = {e["name"]: e["origin"] for kind in ("optimizers", "features", "learners") for e in listing[kind]}
    for name in ("plain_chomp", "clutter_clearance", "ridge_cost"):
        assert origins[name].startswith("guide-plugins:"), listing
    suite = root / "guide.yaml"
    suite.write_text(files["guide.yaml"])
    check = _harness(env, root, "validate", suite)
    assert check.returncode == 0, check.stderr
    run = _harness(env, root, "run", suite, "--out", root / "out", "--cache", root / "cache", "--executor", "serial")
    assert run.returncode == 0, run.stderr
    board = json.loads((root / "out" / "leaderboard.json").read_text())
    rows = {r["method"]: r for r in board["experiments"][0]["rows"]}
    assert rows["ridge_cost"]["n_test_situations"] == 2 and rows["ridge_cost"]["loss_over_min_pct"]["mean"] >= 0
    features = (root / "out" / "features.csv").read_text().splitlines()[0].split(",")
    assert "clutter_clearance" in features
