"""numba's on-disk cache never serves machine code built from an older version of a helper module
(:func:`harness.world.kernels.cache_depends_on`).

numba keys a cached function on its own source file; the helpers it calls, inlined by numba or
linked and inlined by LLVM, are part of the cached code. Two throw-away modules in a temporary
directory play helper and caller: the caller is cached, the helper edited, and a fresh process
must see the new helper.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from tests.helpers import REPO

HELPER = textwrap.dedent("""
    from numba import njit

    @njit({options})
    def helper():
        return {value}
""")
CALLER = textwrap.dedent("""
    import cache_test_helper
    from cache_test_helper import helper
    from numba import njit

    from harness.world.kernels import cache_depends_on

    @njit(cache=True)
    def caller():
        return helper()

    if {tracked}:
        cache_depends_on(globals(), cache_test_helper)
""")


def _call(tmp_path) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache"),
           "PYTHONPATH": os.pathsep.join([str(tmp_path), str(REPO), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", "import cache_test_caller as c; print(c.caller())"], check=False,
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


@pytest.mark.parametrize("options", ['inline="always"', "cache=True"])
@pytest.mark.parametrize("tracked", [True, False])
def test_an_edited_helper_recompiles_its_cached_callers(tmp_path, options, tracked):
    (tmp_path / "cache_test_caller.py").write_text(CALLER.format(tracked=tracked))
    (tmp_path / "cache_test_helper.py").write_text(HELPER.format(options=options, value=1))
    assert _call(tmp_path) == "1"
    assert any(p.suffix == ".nbi" for p in (tmp_path / "numba-cache").rglob("*")), "the caller was not cached"
    (tmp_path / "cache_test_helper.py").write_text(HELPER.format(options=options, value=2))
    # tracked: the caller's cache is stale and it recompiles; untracked: numba alone serves the
    # old machine code (what cache_depends_on is for; this also shows that the test can fail)
    assert _call(tmp_path) == ("2" if tracked else "1")


def test_every_cached_kernel_tracks_the_shared_kernels():
    """Each module that compiles the shared kernels into its own names them as a dependency."""
    from harness_plugins.features import sphere_distances
    from harness_plugins.optimizers import chomp_kernel, covariant_numba
    from numba.core.registry import CPUDispatcher

    from harness.world import cull

    for module in (chomp_kernel, covariant_numba, cull, sphere_distances):
        dispatchers = [d for d in vars(module).values()
                       if isinstance(d, CPUDispatcher) and d.py_func.__module__ == module.__name__]
        assert dispatchers
        for d in dispatchers:
            deps = dict(d._cache._cache_file._source_stamp[1])
            assert "kernels.py" in deps, (module.__name__, d.__name__)
    assert "chomp_kernel.py" in dict(covariant_numba.descend._cache._cache_file._source_stamp[1])
