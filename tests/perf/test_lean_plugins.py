"""The lean driver: a lazy plugin manager imports only the modules that provide the names looked up
(issue 19 item 2), and stays as correct as a full scan for third-party plugins."""

from __future__ import annotations

import importlib.metadata
import json
import subprocess
import sys
import textwrap
import warnings

import pytest

from harness.errors import DuplicatePluginError, UnknownPluginError
from harness.plugins import ENTRY_POINT_GROUP, KINDS, NAME_GROUPS, PluginManager

from tests.helpers import REPO


def _own_entry_points(group: str):
    return [ep for ep in importlib.metadata.entry_points(group=group)
            if getattr(ep.dist, "name", None) == "goalset-harness"]


def test_the_built_in_declarations_are_exactly_what_each_module_registers():
    # a stale declaration would send a lazy lookup to the wrong module (or to the full-scan fallback)
    modules = {ep.value: ep for ep in _own_entry_points(ENTRY_POINT_GROUP)}
    declared = {(kind, ep.name): ep.value for kind in KINDS for ep in _own_entry_points(NAME_GROUPS[kind])}
    assert declared, "pyproject.toml declares no plugin names (is the package installed?)"
    registered = {}
    for value, ep in modules.items():
        pm = PluginManager()
        pm.register_module(ep.load(), name=ep.name, origin=value)
        for kind in KINDS:
            for name in pm.registry[kind]:
                registered[(kind, name)] = value
    assert registered == declared


def _fake_dist(root, dist: str, module: str, body: str, declares: dict[str, list[str]] | None):
    """A tiny installed distribution (dist-info + module) under ``root``, found via sys.path."""
    info = root / f"{dist}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    lines = [f"[{ENTRY_POINT_GROUP}]", f"{module} = {module}"]
    for kind, names in (declares or {}).items():
        lines += [f"[{NAME_GROUPS[kind]}]", *[f"{n} = {module}" for n in names]]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    (root / f"{module}.py").write_text(textwrap.dedent(body))


_LEARNER = """
    from harness import hookimpl
    from harness.api import Learner

    class Mine(Learner):
        variants = (None,)
        def __init__(self, variant=None):
            self.variant = variant

    @hookimpl
    def harness_register_learners(register):
        for name in {names!r}:
            register(name, Mine)
"""


@pytest.fixture
def site(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for name in [m for m in sys.modules if m.startswith("lean_fake_")]:
        del sys.modules[name]


def _loaded(pm: PluginManager) -> set[str]:
    return {m.name for m in pm.modules}


def test_a_lazy_lookup_imports_only_the_declaring_module(site):
    _fake_dist(site, "lean-fake-declared", "lean_fake_declared", _LEARNER.format(names=["closest"]),
               {"learners": ["closest"]})
    pm = PluginManager(lazy=True)
    assert pm.get("learners", "closest").origin == "lean-fake-declared:lean_fake_declared"
    assert _loaded(pm) == {"lean_fake_declared"}
    pm.get("learners", "random")  # a built-in from baselines: that module only
    assert _loaded(pm) == {"lean_fake_declared", "baselines"}
    assert not pm.complete


def test_a_name_looked_up_again_asks_no_distribution_metadata(monkeypatch):
    # the driver looks its optimizer up for every run spec: each lookup used to read every
    # candidate's distribution name from disk again (~0.6 ms each)
    import harness.plugins as plugins_module

    pm = PluginManager(lazy=True)
    first = pm.get("optimizers", "goalset_chomp")
    reads = []
    real = plugins_module._dist_name
    monkeypatch.setattr(plugins_module, "_dist_name", lambda ep: reads.append(ep) or real(ep))
    for _ in range(3):
        assert pm.get("optimizers", "goalset_chomp") is first
    assert reads == []
    pm.get("learners", "random")  # a name not looked up before is still resolved
    assert reads and "baselines" in _loaded(pm)


def test_an_undeclared_module_is_always_imported_so_a_duplicate_is_still_refused(site):
    _fake_dist(site, "lean-fake-undeclared", "lean_fake_undeclared", _LEARNER.format(names=["random"]), None)
    with pytest.raises(DuplicatePluginError, match="random"):
        PluginManager(lazy=True).get("learners", "random")


def test_a_name_no_one_declares_falls_back_to_importing_everything(site):
    # registered by a module whose distribution declares other names only: found all the same
    _fake_dist(site, "lean-fake-stale", "lean_fake_stale", _LEARNER.format(names=["declared", "forgotten"]),
               {"learners": ["declared"]})
    pm = PluginManager(lazy=True)
    assert pm.get("learners", "forgotten").origin == "lean-fake-stale:lean_fake_stale"
    assert pm.complete
    with pytest.raises(UnknownPluginError, match="Did you mean 'neural_net'") as info:
        pm.get("learners", "neural_nett")
    assert "svm" in str(info.value)  # the hint lists every installed learner, as a full scan does


def test_listing_a_lazy_manager_imports_and_reports_everything(site):
    _fake_dist(site, "lean-fake-broken", "lean_fake_broken", "raise ImportError('no such thing')\n",
               {"learners": ["broken_one"]})
    pm = PluginManager(lazy=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        described = pm.describe()
    status = {m["name"]: m["status"] for m in described["plugins"]}
    assert status["lean_fake_broken"] == "broken" and status["neural_net"] == "ok"


def _run_python(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                         cwd=REPO, timeout=300, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_validate_imports_neither_torch_nor_pybullet():
    got = _run_python("""
        import json, sys
        from harness.cli import cli
        try:
            cli(["validate", "scenarios/quickstart.yaml"], standalone_mode=False)
        finally:
            print(json.dumps({m: m in sys.modules for m in ("torch", "pybullet")}))
    """)
    assert got == {"torch": False, "pybullet": False}


def test_a_suite_without_the_neural_net_never_imports_its_module():
    got = _run_python("""
        import json, sys
        from harness.plugins import get_plugin_manager
        pm = get_plugin_manager(lazy=True)
        for kind, name in [("optimizers", "goalset_chomp"), ("features", "minimal"), ("learners", "ioc"),
                           ("learners", "random")]:
            pm.get(kind, name)
        print(json.dumps({"modules": sorted(m.name for m in pm.modules), "torch": "torch" in sys.modules}))
    """)
    assert got == {"modules": ["baselines", "goalset_chomp", "ioc", "minimal_features"], "torch": False}


def test_a_neural_net_fit_leaves_torchs_compiler_stack_unimported():
    """The fit runs eagerly: importing torch._inductor (torch.use_deterministic_algorithms sets its
    config) and torch._dynamo (torch.optim wraps add_param_group to keep torch.compile out of it)
    cost each worker ~1 s. Deterministic mode is still on during the L-BFGS, the caller's mode comes
    back, the predictions are those of a fit with the public calls, and torch is left as it was."""
    got = _run_python("""
        import json, sys
        import torch
        from harness_plugins.learners.neural_net import NeuralNet
        from harness.checks import synthetic_goal_table

        table = synthetic_goal_table(5, seed=1)
        seen, step = [], torch.optim.LBFGS.step
        def recording_step(self, closure):
            seen.append(torch.are_deterministic_algorithms_enabled())
            return step(self, closure)
        torch.optim.LBFGS.step = recording_step
        lean = NeuralNet(max_iter=20).fit(table).score(table).tolist()
        plain = torch.optim.Optimizer.add_param_group.__wrapped__
        out = {"dynamo": "torch._dynamo" in sys.modules, "inductor": "torch._inductor" in sys.modules,
               "cache_left": hasattr(plain, "__dynamo_disable"), "deterministic_in_fit": seen,
               "deterministic_after": torch.are_deterministic_algorithms_enabled()}
        import torch._inductor.config  # now the public calls run: the same predictions
        out["same_with_public_calls"] = NeuralNet(max_iter=20).fit(table).score(table).tolist() == lean
        out["inductor_flag_after"] = torch._inductor.config.deterministic
        print(json.dumps(out))
    """)
    assert got == {"dynamo": False, "inductor": False, "cache_left": False, "deterministic_in_fit": [True, True],
                   "deterministic_after": False, "same_with_public_calls": True, "inductor_flag_after": False}
