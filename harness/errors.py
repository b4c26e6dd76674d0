"""Exceptions with messages a user can act on, and the exit codes of the ``harness`` command.

Every error the core raises for a user to act on is a :class:`HarnessError`; its class decides the
exit code (``exit_code``), and the CLI maps nothing else. The codes themselves are the constants
below; this module is the one place that defines them.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_REGRESSION = 1      # ``harness compare``: something got worse beyond tolerance
EXIT_BAD_INPUT = 2       # bad input or usage: a suite, a plugin name, a file, an unusable executor
EXIT_FAILED = 3          # some optimizer runs or methods failed; everything else was still written
EXIT_INTERRUPTED = 130   # Ctrl-C; finished runs are kept in the cache


class HarnessError(Exception):
    """Base class; ``exit_code`` is what the CLI exits with."""

    exit_code = EXIT_BAD_INPUT


class BadInputError(HarnessError):
    """Bad input or usage: a suite, a plugin name, a file (exit 2)."""

    exit_code = EXIT_BAD_INPUT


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


class PluginContractError(HarnessError):
    """A plugin registered something that breaks its contract (e.g. a feature column named like an
    outcome); the message names the plugin and the rule."""


class SceneError(BadInputError):
    """A situation cannot be built (every goal dropped, target off the table, ...)."""


class ExecutorError(HarnessError):
    """The executor itself cannot work: its package is missing (``--executor dask`` without dask),
    workers die on start-up, the scheduler is unreachable (exit 2: fix the set-up and run again)."""

    exit_code = EXIT_BAD_INPUT
