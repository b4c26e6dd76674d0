"""harness/world/ is a pure model: it imports nothing of the core but harness.errors (docs/design.md §3).

Every import statement of every module under harness/world/ is parsed (function-level imports
included, so a lazy import cannot hide a dependency); anything outside the standard library, the
world model itself, ``harness.errors`` and the numeric/robotics libraries the model is built on
fails, naming the file and line.
"""

import ast
import sys
from pathlib import Path

WORLD = Path(__file__).resolve().parents[2] / "harness" / "world"
# numpy/scipy: arrays and rotations; pinocchio: kinematics; fcl: collision; numba: the shared kernels
# (llvmlite, numba's code generator: the libm sincos call of kernels.sincos); yaml: the robot data
# files; pybullet_data: where the URDFs and meshes those files name live
ALLOWED_THIRD_PARTY = {"numpy", "scipy", "pinocchio", "fcl", "numba", "llvmlite", "yaml", "pybullet_data"}
ALLOWED_CORE = ("harness.errors", "harness.world")


def _imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: inside harness.world by construction
                yield node.lineno, "harness.world"
            else:
                yield node.lineno, node.module or ""


def _allowed(module: str) -> bool:
    top = module.split(".")[0]
    if top == "harness":
        return any(module == m or module.startswith(m + ".") for m in ALLOWED_CORE)
    return top in ALLOWED_THIRD_PARTY or top in sys.stdlib_module_names


def test_world_imports_only_the_model_and_its_libraries():
    files = sorted(WORLD.rglob("*.py"))
    assert len(files) > 5
    bad = [f"harness/world/{p.relative_to(WORLD)}:{line}: imports {mod}"
           for p in files for line, mod in _imports(p) if not _allowed(mod)]
    assert not bad, "harness/world/ must not reach outside the model:\n" + "\n".join(bad)


def test_the_check_catches_a_core_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from harness.suite import GoalSetSpec\n    import pandas\n")
    found = [mod for _, mod in _imports(bad) if not _allowed(mod)]
    assert found == ["harness.suite", "pandas"]
