"""Plugin discovery through entry points, helpful errors, broken and disabled plugins (issue 2)."""

import json
import shutil
import subprocess
import sys
import textwrap

import pytest

from harness import hookimpl
from harness.errors import DuplicatePluginError, UnknownPluginError
from harness.plugins import PluginManager, get_plugin_manager

from tests.helpers import REPO, run_harness

BUILTIN_LEARNERS = {"svm", "ioc", "linear_regression", "gaussian_process", "neural_net", "ranking",
                    "random", "nearest_neighbour", "nearest_neighbour_goal", "oracle",
                    "shortest_distance", "cheapest_straight_line"}


class _Registers:
    def __init__(self, kind, *names):
        self.kind, self.names = kind, names

    @hookimpl
    def harness_register_learners(self, register):
        if self.kind == "learners":
            for n in self.names:
                register(n, dict)


def test_duplicate_name_names_both_origins():
    pm = PluginManager()
    pm.register_module(_Registers("learners", "svm"), name="first", origin="dist-a:mod_a")
    with pytest.raises(DuplicatePluginError) as info:
        pm.register_module(_Registers("learners", "svm"), name="second", origin="dist-b:mod_b")
    assert "dist-a:mod_a" in str(info.value) and "dist-b:mod_b" in str(info.value)


def test_unknown_name_lists_known_and_suggests_closest():
    pm = PluginManager()
    pm.register_module(_Registers("learners", "gaussian_process", "ioc"), name="p")
    with pytest.raises(UnknownPluginError) as info:
        pm.get("learners", "gausian_process")
    msg = str(info.value)
    assert "Did you mean 'gaussian_process'?" in msg and "Known learners: gaussian_process, ioc" in msg


def test_a_failing_hook_does_not_hide_other_plugins():
    class Boom:
        @hookimpl
        def harness_register_learners(self, register):
            raise RuntimeError("boom")

    pm = PluginManager()
    with pytest.warns(RuntimeWarning, match="boom"):
        pm.register_module(Boom(), name="boom")
    pm.register_module(_Registers("learners", "fine"), name="ok")
    assert pm.names("learners") == ["fine"]
    assert {m.name: m.status for m in pm.modules} == {"boom": "broken", "ok": "ok"}


def test_builtins_come_through_entry_points():
    pm = get_plugin_manager(refresh=True)
    origins = {e.origin for kind in pm.registry.values() for e in kind.values()}
    assert all(o.startswith("goalset-harness:harness_plugins.") for o in origins)
    assert {"chomp", "goalset_chomp"} <= set(pm.names("optimizers"))
    assert "minimal" in pm.names("features")
    assert BUILTIN_LEARNERS <= set(pm.names("learners"))


def _fake_distribution(root, dist_name, entry_name, module_name, module_source):
    """A minimal installed distribution (dist-info + module) on a directory for sys.path."""
    root.mkdir(parents=True, exist_ok=True)
    (root / f"{module_name}.py").write_text(textwrap.dedent(module_source))
    info = root / f"{dist_name.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist_name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[harness]\n{entry_name} = {module_name}\n")


def test_broken_plugin_is_reported_and_the_others_work(tmp_path):
    _fake_distribution(tmp_path / "site", "broken-plugin", "broken_plugin", "broken_plugin_mod",
                       "raise ImportError('this plugin is broken on purpose')\n")
    env = {"PYTHONPATH": str(tmp_path / "site")}
    result = run_harness("list", "--json", env=env)
    assert result.returncode == 0, result.stderr
    listing = json.loads(result.stdout)
    broken = [p for p in listing["plugins"] if p["name"] == "broken_plugin"]
    assert broken and broken[0]["status"] == "broken" and "broken on purpose" in broken[0]["error"]
    assert "broken on purpose" in result.stderr  # a warning, not silence
    assert BUILTIN_LEARNERS <= {e["name"] for e in listing["learners"]}
    # --strict-plugins (or the environment variable) makes it fatal
    strict = run_harness("list", "--json", "--strict-plugins", env=env)
    assert strict.returncode == 2 and "broken on purpose" in strict.stderr
    strict_env = run_harness("list", "--json", env={**env, "HARNESS_STRICT_PLUGINS": "1"})
    assert strict_env.returncode == 2


def test_disable_plugins_skips_named_modules():
    result = run_harness("list", "--json", env={"HARNESS_DISABLE_PLUGINS": "svm,ioc"})
    listing = json.loads(result.stdout)
    names = {e["name"] for e in listing["learners"]}
    assert "svm" not in names and "ioc" not in names and "ranking" in names
    assert {p["name"]: p["status"] for p in listing["plugins"]}["svm"] == "disabled"


@pytest.mark.slow
def test_example_plugin_package_is_found_through_its_entry_point(tmp_path):
    target = tmp_path / "site"
    source = tmp_path / "src"  # a copy, so the build leaves nothing in the repository
    shutil.copytree(REPO / "examples" / "harness-plugin-example", source,
                    ignore=shutil.ignore_patterns("build", "*.egg-info"))
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(source)],
        capture_output=True, text=True, timeout=300,
    )
    assert install.returncode == 0, install.stderr
    result = run_harness("list", "--json", env={"PYTHONPATH": str(target)})
    assert result.returncode == 0, result.stderr
    listing = json.loads(result.stdout)
    learners = {e["name"]: e for e in listing["learners"]}
    features = {e["name"]: e for e in listing["features"]}
    assert learners["knn_regression"]["origin"].startswith("harness-plugin-example:")
    assert features["joint_limit_margin"]["status"] == "ok"
