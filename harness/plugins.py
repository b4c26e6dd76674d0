"""Plugin manager: entry-point discovery, per-plugin hook calls, registries with helpful errors.

Built-in plugins live in ``harness_plugins`` and are listed in this project's own ``harness``
entry-point group, so the core never imports them by name (docs/design.md §3, §4).
"""

from __future__ import annotations

import difflib
import importlib.metadata
import os
import traceback
import warnings
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Callable

import pluggy

from harness import hookspecs
from harness.errors import DuplicatePluginError, PluginContractError, PluginLoadError, UnknownPluginError

ENTRY_POINT_GROUP = "harness"
KINDS = ("optimizers", "features", "learners")
_HOOKS = {kind: f"harness_register_{kind}" for kind in KINDS}
#: Optional declarations of the names each plugin module registers (see :class:`_EntryPointIndex`).
NAME_GROUPS = {kind: f"{ENTRY_POINT_GROUP}.{kind}" for kind in KINDS}


@dataclass(frozen=True)
class Entry:
    """One registered factory."""

    kind: str
    name: str
    factory: Callable[..., Any]
    origin: str  # "distribution:module", where it came from
    status: str = "ok"


@dataclass
class PluginModule:
    """One plugin module as discovered (loaded, broken or disabled)."""

    name: str
    origin: str
    status: str  # ok | broken | disabled
    error: str = ""


@dataclass
class PluginManager:
    """Holds the pluggy manager, what each plugin registered, and what failed to load."""

    strict: bool = False
    disabled: frozenset[str] = frozenset()
    modules: list[PluginModule] = field(default_factory=list)
    registry: dict[str, dict[str, Entry]] = field(default_factory=lambda: {k: {} for k in KINDS})
    #: Import a plugin module only when a name it provides is looked up (:meth:`get`).
    lazy: bool = False
    #: Every entry point was imported (or found broken or disabled).
    complete: bool = False

    def __post_init__(self) -> None:
        self.pm = pluggy.PluginManager("harness")
        self.pm.add_hookspecs(hookspecs)
        self._seen: set[tuple[str, str]] = set()  # (distribution, entry-point name) already handled
        self._resolved: set[tuple[str, str]] = set()  # (kind, name) a lazy lookup has imported for
        self._index: _EntryPointIndex | None = None

    # -- discovery -------------------------------------------------------------------------
    def _entry_points(self) -> _EntryPointIndex:
        if self._index is None:
            self._index = _EntryPointIndex.scan()
        return self._index

    def load_entry_points(self) -> None:
        """Import every plugin module (``harness list``; the fallback of a lazy lookup)."""
        for ep in self._entry_points().modules:
            self._load_entry_point(ep)
        self.complete = True

    def _load_entry_point(self, ep: importlib.metadata.EntryPoint) -> None:
        ident = (_dist_name(ep), ep.name)
        if ident in self._seen:
            return
        self._seen.add(ident)
        origin = f"{ident[0]}:{ep.value}"
        if ep.name in self.disabled:
            self.modules.append(PluginModule(ep.name, origin, "disabled"))
            return
        try:
            module = ep.load()
        except Exception as exc:  # a broken third-party plugin must not take the others down
            message = f"plugin {ep.name!r} ({origin}) failed to import: {type(exc).__name__}: {exc}"
            if self.strict:
                raise PluginLoadError(message) from exc
            warnings.warn(message, RuntimeWarning, stacklevel=2)
            self.modules.append(PluginModule(ep.name, origin, "broken", traceback.format_exc(limit=3)))
            return
        self.register_module(module, name=ep.name, origin=origin)

    def _resolve(self, kind: str, name: str) -> None:
        """Lazy managers: import what may register ``kind``/``name``, least first.

        Modules that declare nothing may register anything, so they are always imported, and so
        are all the modules that declare the name: a name registered twice is refused as by a full
        scan. If it is still missing (a declaration out of date, a typo), everything is imported,
        so the answer and the "did you mean" hint are those of a full scan.
        """
        if not self.lazy or self.complete or (kind, name) in self._resolved:
            return
        index = self._entry_points()
        for ep in index.undeclared + index.providers.get((kind, name), ()):
            self._load_entry_point(ep)
        if name not in self.registry[kind]:
            self.load_entry_points()
        # a second lookup would import nothing new, only ask every candidate's distribution its
        # name again (a metadata read, ~0.6 ms each, once per run spec before this)
        self._resolved.add((kind, name))

    def register_module(self, module: ModuleType | object, name: str, origin: str | None = None) -> None:
        """Register a plugin module (or object with hookimpls) and collect its registrations."""
        origin = origin or getattr(module, "__name__", name)
        self.pm.register(module, name=name)
        status = "ok"
        error = ""
        for kind, hook_name in _HOOKS.items():
            hook = getattr(self.pm.hook, hook_name)
            for impl in hook.get_hookimpls():
                if impl.plugin is not module:
                    continue
                # Each implementation is called on its own so one failure cannot hide the others.
                try:
                    impl.function(register=self._registrar(kind, origin))
                except DuplicatePluginError:
                    raise
                except Exception as exc:
                    message = f"plugin {name!r} ({origin}) failed in {hook_name}: {type(exc).__name__}: {exc}"
                    if self.strict:
                        raise PluginLoadError(message) from exc
                    warnings.warn(message, RuntimeWarning, stacklevel=2)
                    status, error = "broken", traceback.format_exc(limit=3)
        self.modules.append(PluginModule(name, origin, status, error))

    def _registrar(self, kind: str, origin: str) -> Callable[[str, Callable[..., Any]], None]:
        def register(name: str, factory: Callable[..., Any]) -> None:
            if kind == "features":
                _refuse_reserved_columns(name, factory, origin)
            existing = self.registry[kind].get(name)
            if existing is not None:
                raise DuplicatePluginError(
                    f"{kind[:-1]} {name!r} is registered twice: by {existing.origin} and by {origin}"
                )
            self.registry[kind][name] = Entry(kind, name, factory, origin)

        return register

    # -- lookup ----------------------------------------------------------------------------
    def names(self, kind: str) -> list[str]:
        if self.lazy and not self.complete:
            self.load_entry_points()
        return sorted(self.registry[kind])

    def get(self, kind: str, name: str) -> Entry:
        self._resolve(kind, name)
        try:
            return self.registry[kind][name]
        except KeyError:
            known = self.names(kind)  # a lazy manager has imported (or disabled) every module now
            disabled = [m.name for m in self.modules if m.status == "disabled"]
            raise UnknownPluginError(unknown_name_message(kind, name, known, disabled)) from None

    def create(self, kind: str, name: str, **params: Any) -> Any:
        return self.get(kind, name).factory(**params)

    def describe(self) -> dict[str, list[dict[str, str]]]:
        """What ``harness list --json`` prints (every plugin module imported, broken ones listed)."""
        if self.lazy and not self.complete:
            self.load_entry_points()
        out: dict[str, list[dict[str, str]]] = {
            kind: [{"name": e.name, "origin": e.origin, "status": e.status} for _, e in sorted(entries.items())]
            for kind, entries in self.registry.items()
        }
        out["plugins"] = [
            {"name": m.name, "origin": m.origin, "status": m.status, **({"error": m.error} if m.error else {})}
            for m in self.modules
        ]
        return out


def _dist_name(ep: importlib.metadata.EntryPoint) -> str:
    return getattr(ep.dist, "name", None) or "?"


@dataclass(frozen=True)
class _EntryPointIndex:
    """The ``harness`` entry points, and which of them declare the names they register.

    A distribution may declare, beside each module in its ``harness`` group, the names that module
    registers, in the groups ``harness.optimizers``, ``harness.features`` and ``harness.learners``
    (entry-point name = plugin name, value = the module, as in the ``harness`` group)::

        [project.entry-points."harness.learners"]
        closest = "my_plugin"

    Reading the declarations costs one scan of the installed distributions' metadata and imports
    nothing, so a lazy manager imports only the modules a suite names. The declaration is optional:
    a module that declares nothing is imported whenever a lazy manager looks anything up.
    """

    modules: tuple[importlib.metadata.EntryPoint, ...]      # the ``harness`` group, by name
    providers: dict[tuple[str, str], tuple[importlib.metadata.EntryPoint, ...]]  # (kind, name) ->
    undeclared: tuple[importlib.metadata.EntryPoint, ...]   # modules whose distribution declares nothing

    @classmethod
    def scan(cls) -> _EntryPointIndex:
        every = importlib.metadata.entry_points()
        modules = tuple(sorted(every.select(group=ENTRY_POINT_GROUP), key=lambda e: e.name))
        by_module: dict[tuple[str, str], list] = {}
        for ep in modules:
            by_module.setdefault((_dist_name(ep), ep.value), []).append(ep)
        providers: dict[tuple[str, str], list] = {}
        declared: set[tuple[str, str]] = set()
        for kind, group in NAME_GROUPS.items():
            for decl in every.select(group=group):
                targets = by_module.get((_dist_name(decl), decl.value), [])
                providers.setdefault((kind, decl.name), []).extend(targets)
                declared.update((_dist_name(ep), ep.name) for ep in targets)
        return cls(modules, {k: tuple(v) for k, v in providers.items()},
                   tuple(ep for ep in modules if (_dist_name(ep), ep.name) not in declared))


def unknown_name_message(kind: str, name: str, known: list[str], disabled: list[str] = ()) -> str:
    """"unknown learner 'x'. Did you mean ...? Known learners: ...", and, when plugin modules are
    disabled (``HARNESS_DISABLE_PLUGINS``), which: the name may be one of theirs."""
    singular = kind[:-1]
    if name in disabled:
        return (f"{singular} {name!r} comes from the plugin module {name!r}, which HARNESS_DISABLE_PLUGINS "
                "disables; remove it from that variable to use it")
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    off = (f" (plugin module(s) disabled by HARNESS_DISABLE_PLUGINS, which may provide it: "
           f"{', '.join(disabled)})") if disabled else ""
    return f"unknown {singular} {name!r}.{hint} Known {kind}: {', '.join(known) or '(none)'}{off}"


def _refuse_reserved_columns(name: str, factory: Any, origin: str) -> None:
    """A feature class whose declared ``columns`` name an outcome (or another reserved column) is
    refused when it registers: outcomes can never be inputs. Columns that depend on the parameters
    are checked again when the plugin is built."""
    from harness.api import reserved_column

    declared = getattr(factory, "columns", ())  # the class attribute, if the factory is a class
    if isinstance(declared, (tuple, list)):
        bad = [c for c in declared if isinstance(c, str) and reserved_column(c)]
        if bad:
            raise PluginContractError(
                f"feature {name!r} ({origin}) declares the reserved column(s) {', '.join(map(repr, bad))}: "
                "outcome and identity columns can never be features; refused"
            )


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in {"1", "true", "yes", "on"}


_MANAGER: PluginManager | None = None


def get_plugin_manager(strict: bool | None = None, refresh: bool = False,
                       lazy: bool | None = None) -> PluginManager:
    """The process-wide plugin manager, built on first use from the installed entry points.

    ``HARNESS_STRICT_PLUGINS=1`` makes import failures fatal; ``HARNESS_DISABLE_PLUGINS=a,b`` skips
    the named plugin modules (entry-point names). ``lazy=True`` (``harness run`` and ``validate``)
    imports a plugin module only when a name it provides is looked up; ``lazy=False`` imports every
    module now (also into an existing lazy manager); ``None`` keeps the existing manager as it is.
    """
    global _MANAGER
    strict = _env_flag("HARNESS_STRICT_PLUGINS") if strict is None else strict
    if _MANAGER is None or refresh or (strict and not _MANAGER.strict):
        disabled = frozenset(
            s.strip() for s in os.environ.get("HARNESS_DISABLE_PLUGINS", "").split(",") if s.strip()
        )
        manager = PluginManager(strict=strict, disabled=disabled, lazy=bool(lazy))
        if not lazy:
            manager.load_entry_points()
        _MANAGER = manager
    elif lazy is False and not _MANAGER.complete:
        _MANAGER.load_entry_points()
    return _MANAGER
