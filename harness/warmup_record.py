"""What a finished kernel warm-up compiled, and whether numba's on-disk cache still serves all of it
(harness/warmup.py; docs/design.md §4).

With the kernels already in numba's cache, the background warm-up processes only import the
optimizer and load what every worker loads again before its first run anyway: about 2.5 s of CPU
each, spent while the workers build the goal sets. So a warm-up process that finishes writes a
*record* of the compiled functions it holds (module, name and signatures of each numba dispatcher
with a cache), and the next driver asks numba itself whether its cache would serve every one of
them: the index must be numba's version, carry the source stamp numba computes for the function
now (its file, and the helpers :func:`harness.world.kernels.cache_depends_on` adds), and hold the
entry for each signature on this machine's CPU (the key numba's own lookup uses) with its data
file present. Then the warm-up is skipped; otherwise, or if anything here fails, it runs as before.

Only for optimizers that declare their warm-up is nothing but numba's cache
(:func:`harness.api.optimizer_warm_up_numba_only`); the record also names the optimizer module's
and its warm-up's sources, so a changed warm-up that would touch other kernels is run again.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import logging
import os
import pickle
import sys
from pathlib import Path
from typing import Any

log = logging.getLogger("harness.warmup")

FORMAT = 1


def record_path(factory: Any, optimizer_name: str, robot_name: str, part: int, parts: int) -> Path:
    """Where the record of warm-up process ``part`` of ``parts`` lives: beside numba's cache
    (``$NUMBA_CACHE_DIR``, else the optimizer module's ``__pycache__``)."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(os.path.dirname(inspect.getfile(factory)), "__pycache__")
    return Path(base) / f"harness-warm-up.{optimizer_name}.{robot_name}.{part + 1}of{parts}.pkl"


def _source_hash(factory: Any) -> str:
    """The sources of the optimizer's module and of its warm-up function."""
    from harness.api import optimizer_warm_up

    files = {inspect.getfile(factory)}
    hook = optimizer_warm_up(factory)
    if hook is not None:
        files.add(inspect.getfile(inspect.unwrap(hook)))
    digest = hashlib.sha256()
    for name in sorted(files):
        with open(name, "rb") as fh:
            digest.update(hashlib.sha256(fh.read()).digest())
    return digest.hexdigest()


def _cached_dispatchers() -> list[tuple[str, str, list]]:
    """(module, name, signatures) of every numba dispatcher with an on-disk cache that holds
    compiled code in this process."""
    from numba.core.registry import CPUDispatcher

    out = []
    for module_name, module in list(sys.modules.items()):
        for name, obj in list(vars(module).items()) if module is not None else ():
            if (isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == module_name and obj.signatures
                    and getattr(getattr(obj, "_cache", None), "_cache_file", None) is not None):
                out.append((module_name, name, list(obj.signatures)))
    return sorted(out, key=lambda entry: entry[:2])


def write_record(path: Path, factory: Any) -> None:
    """In a warm-up process, after the warm-up: record the compiled functions it holds (a file
    written whole or not at all; a directory that cannot be written means no record)."""
    try:
        data = pickle.dumps({"format": FORMAT, "optimizer_source": _source_hash(factory),
                             "functions": _cached_dispatchers()})
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except Exception as exc:  # noqa: BLE001 - without a record the next driver simply warms up again
        log.debug("no warm-up record written to %s: %s", path, exc)


def cache_serves(path: Path, factory: Any) -> bool:
    """Whether numba's cache would serve every function the record at ``path`` lists (see the
    module docstring); ``False`` without a record, for an empty one, or on any doubt."""
    try:
        record = pickle.loads(path.read_bytes())
        if record.get("format") != FORMAT or record.get("optimizer_source") != _source_hash(factory):
            return False
        functions = record["functions"]
        if not functions:
            return False
        for module_name, name, signatures in functions:
            dispatcher = getattr(importlib.import_module(module_name), name)
            cache = dispatcher._cache
            cache_file = cache._cache_file
            overloads = cache_file._load_index()  # {} unless numba's version and the source stamp match
            dispatcher.targetctx.refresh()
            codegen = dispatcher.targetctx.codegen()
            for signature in signatures:
                data = overloads.get(cache._index_key(signature, codegen))
                if data is None or not os.path.exists(os.path.join(cache_file._cache_path, data)):
                    return False
        return True
    except Exception as exc:  # noqa: BLE001 - another numba, a moved file, a broken record: warm up
        log.debug("the warm-up record %s does not vouch for the cache: %s", path, exc)
        return False
