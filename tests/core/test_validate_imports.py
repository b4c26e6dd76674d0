"""`harness validate` and `harness list` import none of the heavy libraries (issue 19 item 2).

Validation checks names, signatures and parameter values; it never fits, samples, solves or builds a
table, so the libraries that only those need stay out of the process: scikit-learn (1.5 s, through
scipy.stats), pandas, scipy (scipy.spatial's Rotation), numba (the optimizer's kernels), pinocchio
and python-fcl (the world model), torch and pybullet. The check reads ``sys.modules`` in a fresh
interpreter after the command ran, so it fails as soon as one of them is imported at a module's top
level anywhere on the command's path, whatever the machine's speed.
"""

import json
import subprocess
import sys
import textwrap

import pytest

from tests.helpers import REPO

HEAVY = ("sklearn", "pandas", "scipy", "numba", "pinocchio", "fcl", "torch", "pybullet")


def _imported_after(args: list[str]) -> dict[str, bool]:
    code = textwrap.dedent(f"""
        import json, sys
        from harness.cli import cli
        try:
            cli({args!r}, standalone_mode=False)
        finally:
            print(json.dumps({{m: m in sys.modules for m in {HEAVY!r}}}), file=sys.stderr)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                         timeout=300, check=True)
    return json.loads(out.stderr.strip().splitlines()[-1])


@pytest.mark.parametrize("suite", ["scenarios/fig9_main.yaml", "scenarios/quickstart.yaml"])
def test_validate_imports_no_heavy_library(suite):
    assert _imported_after(["validate", suite]) == dict.fromkeys(HEAVY, False)


def test_list_imports_every_plugin_module_but_no_heavy_library():
    got = _imported_after(["list", "--json"])
    assert got == dict.fromkeys(HEAVY, False)


def test_a_solve_in_a_fresh_process_finds_its_lazily_imported_kernels():
    # solve() turns any exception into status "error", so a lazy import gone wrong would not raise
    code = textwrap.dedent("""
        import json, sys
        from harness.checks import example_problem
        from harness.plugins import get_plugin_manager
        pm = get_plugin_manager(lazy=True)
        problem = example_problem()
        result = pm.create("optimizers", "goalset_chomp", max_iterations=5).solve(problem)
        print(json.dumps({"status": result.status, "message": result.message, "numba": "numba" in sys.modules}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                         timeout=600, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["status"] != "error", got["message"]
    assert got["numba"]
