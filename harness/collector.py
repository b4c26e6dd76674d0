"""The cyclic garbage collector of the harness's own processes: what they imported is not scanned again.

CPython's full (generation-2) collection walks every container object the process tracks, and a
worker that has imported torch and scikit-learn for the methods stage tracks ~300,000 of them,
nearly all modules, classes, functions and their dicts, which live until the process ends: one
full collection then takes ~140 ms (~35 ms before those imports). fig9_main's run counted 8 of
them in each worker and 11 in the driver, ~2.7 s of CPU spent re-proving that imported modules
are still alive (``gc.callbacks``, 2026-12-24).

:func:`freeze_imports` moves every object the collector tracks into its permanent generation
(``gc.freeze``) when modules were imported since its last call, and does nothing otherwise: the
imported objects are never scanned again, the collector's later work is the objects created
after. The harness calls it where imports have just happened: in a process-pool worker after
each task (the first runs import the optimizer, the first fits torch and scikit-learn) and in the
driver between stages. It is cheap (a collection of the young generations and a list splice),
and it changes no result: a frozen object is freed by its reference count as ever; only
a reference cycle that was already garbage when frozen is never collected, and the rule "only
after an import" keeps those to the few an import leaves behind.

Only the harness's own processes take part (:func:`manage`: the ``harness`` command and its
process-pool workers; the render process collects little, 0.2 s a run); a program that imports
:mod:`harness` as a library, or calls ``run_suite`` from it, keeps its collector as it was, and so
does a dask worker.
``HARNESS_FREEZE_IMPORTS=0`` in the environment turns it off.
"""

from __future__ import annotations

import gc
import os
import sys

_managed = False
_modules_when_frozen = -1


def manage() -> bool:
    """Let :func:`freeze_imports` act in this process (unless ``HARNESS_FREEZE_IMPORTS=0``); whether it will."""
    global _managed
    _managed = os.environ.get("HARNESS_FREEZE_IMPORTS", "1").strip().lower() not in ("0", "false", "no", "off")
    return _managed


def freeze_imports() -> bool:
    """``gc.freeze()`` if modules were imported since the last call (or never called) in a process
    that :func:`manage` s its collector; whether it froze."""
    global _modules_when_frozen
    if not _managed:
        return False
    n = len(sys.modules)
    if n == _modules_when_frozen:
        return False
    gc.collect(1)  # the young generations' garbage first (cheap): it is not frozen with the rest
    gc.freeze()
    _modules_when_frozen = n
    return True
