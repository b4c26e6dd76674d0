"""Plugin manager: entry-point discovery, per-plugin hook calls, registries with helpful errors.

Built-in plugins live in ``harness_plugins`` and are listed in this project's own ``harness``
entry-point group, so the core never imports them by name (DESIGN §3, §4).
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
from harness.errors import DuplicatePluginError, PluginLoadError, UnknownPluginError

ENTRY_POINT_GROUP = "harness"
KINDS = ("optimizers", "features", "learners")
_HOOKS = {kind: f"harness_register_{kind}" for kind in KINDS}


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

    def __post_init__(self) -> None:
        self.pm = pluggy.PluginManager("harness")
        self.pm.add_hookspecs(hookspecs)

    # -- discovery -------------------------------------------------------------------------
    def load_entry_points(self) -> None:
        for ep in sorted(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            dist = getattr(ep.dist, "name", None) or "?"
            origin = f"{dist}:{ep.value}"
            if ep.name in self.disabled:
                self.modules.append(PluginModule(ep.name, origin, "disabled"))
                continue
            try:
                module = ep.load()
            except Exception as exc:  # a broken third-party plugin must not take the others down
                message = f"plugin {ep.name!r} ({origin}) failed to import: {type(exc).__name__}: {exc}"
                if self.strict:
                    raise PluginLoadError(message) from exc
                warnings.warn(message, RuntimeWarning, stacklevel=2)
                self.modules.append(PluginModule(ep.name, origin, "broken", traceback.format_exc(limit=3)))
                continue
            self.register_module(module, name=ep.name, origin=origin)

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
            existing = self.registry[kind].get(name)
            if existing is not None:
                raise DuplicatePluginError(
                    f"{kind[:-1]} {name!r} is registered twice: by {existing.origin} and by {origin}"
                )
            self.registry[kind][name] = Entry(kind, name, factory, origin)

        return register

    # -- lookup ----------------------------------------------------------------------------
    def names(self, kind: str) -> list[str]:
        return sorted(self.registry[kind])

    def get(self, kind: str, name: str) -> Entry:
        try:
            return self.registry[kind][name]
        except KeyError:
            raise UnknownPluginError(unknown_name_message(kind, name, self.names(kind))) from None

    def create(self, kind: str, name: str, **params: Any) -> Any:
        return self.get(kind, name).factory(**params)

    def describe(self) -> dict[str, list[dict[str, str]]]:
        """What ``harness list --json`` prints."""
        out: dict[str, list[dict[str, str]]] = {
            kind: [{"name": e.name, "origin": e.origin, "status": e.status} for _, e in sorted(entries.items())]
            for kind, entries in self.registry.items()
        }
        out["plugins"] = [
            {"name": m.name, "origin": m.origin, "status": m.status, **({"error": m.error} if m.error else {})}
            for m in self.modules
        ]
        return out


def unknown_name_message(kind: str, name: str, known: list[str]) -> str:
    singular = kind[:-1]
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.5)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    return f"unknown {singular} {name!r}.{hint} Known {kind}: {', '.join(known) or '(none)'}"


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in {"1", "true", "yes", "on"}


_MANAGER: PluginManager | None = None


def get_plugin_manager(strict: bool | None = None, refresh: bool = False) -> PluginManager:
    """The process-wide plugin manager, built on first use from the installed entry points.

    ``HARNESS_STRICT_PLUGINS=1`` makes import failures fatal; ``HARNESS_DISABLE_PLUGINS=a,b`` skips
    the named plugin modules (entry-point names).
    """
    global _MANAGER
    strict = _env_flag("HARNESS_STRICT_PLUGINS") if strict is None else strict
    if _MANAGER is None or refresh or (strict and not _MANAGER.strict):
        disabled = frozenset(
            s.strip() for s in os.environ.get("HARNESS_DISABLE_PLUGINS", "").split(",") if s.strip()
        )
        manager = PluginManager(strict=strict, disabled=disabled)
        manager.load_entry_points()
        _MANAGER = manager
    return _MANAGER
