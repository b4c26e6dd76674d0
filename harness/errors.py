"""Exceptions with messages a user can act on. Each maps to a CLI exit code (DESIGN §6)."""

from __future__ import annotations


class HarnessError(Exception):
    """Base class; ``exit_code`` is what the CLI exits with."""

    exit_code = 2


class BadInputError(HarnessError):
    """Bad input or usage: a suite, a plugin name, a file (exit 2)."""

    exit_code = 2


class SuiteError(BadInputError):
    """One or more problems in a suite file, each already formatted as ``FILE:LINE:COL: message``."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class UnknownPluginError(BadInputError):
    """A suite or command named a plugin nobody registered."""


class DuplicatePluginError(HarnessError):
    """Two plugins registered the same name; the message names both origins."""


class PluginLoadError(HarnessError):
    """A plugin module failed to import (fatal only with --strict-plugins)."""


class SceneError(BadInputError):
    """A situation cannot be built (every goal dropped, target off the table, ...)."""


class RunsFailedError(HarnessError):
    """Some optimizer runs failed; the results that exist were still written (exit 3)."""

    exit_code = 3
