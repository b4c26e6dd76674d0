"""Test-only plugin that is noisy the way real ones are: it warns and logs at import and while it
registers (see ``../README.md``). The harness must keep all of it off stdout."""

from __future__ import annotations

import logging
import sys
import warnings

from harness import hookimpl

warnings.warn("noisy_plugin: a UserWarning at import", UserWarning)
warnings.warn("noisy_plugin: a DeprecationWarning at import", DeprecationWarning)
logging.getLogger("noisy_plugin").warning("noisy_plugin: a logging warning at import")
print("noisy_plugin: a message on stderr at import", file=sys.stderr)


@hookimpl
def harness_register_learners(register):
    warnings.warn("noisy_plugin: a RuntimeWarning while registering", RuntimeWarning)
