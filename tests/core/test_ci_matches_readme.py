"""The README's two quickstart commands are what CI runs first, verbatim (issue 16 item 5), and the
tests that need an optional extra are marked so CI can run them once it has installed the extras."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def readme_quickstart() -> list[str]:
    section = (REPO / "README.md").read_text().split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    return [ln for ln in block.splitlines() if ln.strip()]


def ci_commands() -> list[str]:
    """The commands of .ci/run in order: no comments, echoes, shell options, exit-code plumbing or
    function bodies."""
    out, in_function = [], False
    for line in (REPO / ".ci" / "run").read_text().splitlines():
        stripped = line.strip()
        if re.match(r"^\w+\(\) \{$", stripped):
            in_function = True
        if in_function:
            in_function = stripped != "}"
            continue
        if not stripped or stripped.startswith(("#", "echo ", "set ", "cd ", "rc=", "[ ", "check_pytest")):
            continue
        out.append(line.split("  #")[0].rstrip())
    return out


def test_ci_begins_with_the_readme_quickstart_verbatim():
    quickstart = readme_quickstart()
    assert quickstart == ['pip install -e ".[test]" && harness run scenarios/quickstart.yaml --out runs/quickstart',
                          "python -m pytest"]
    assert ci_commands()[:2] == quickstart


def test_ci_then_installs_the_extras_and_runs_the_tests_that_need_them():
    rest = ci_commands()[2:]
    installs = [i for i, c in enumerate(rest) if "pip install" in c and ".[test,dask]" in c]
    runs = [i for i, c in enumerate(rest) if c == "python -m pytest -m extra"]
    assert installs and runs and installs[0] < runs[0]


def test_the_dask_tests_carry_the_extra_marker():
    from tests.experience.dask_cluster import needs_dask

    names = {m.name for m in needs_dask}
    assert names == {"extra", "skipif"}
    (skip,) = [m for m in needs_dask if m.name == "skipif"]
    assert "pip install -e '.[dask]'" in skip.kwargs["reason"]
