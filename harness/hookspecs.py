"""The plugin contract: pluggy markers and hook specifications.

A plugin is a module listed in the ``harness`` entry-point group of its distribution::

    [project.entry-points.harness]
    my_pkg = "my_pkg.plugin"

and implements one or more of the hooks below with ``@harness.hookimpl``. Each hook receives a
``register(name, factory)`` callback (the pattern of ``llm`` and datasette). What a factory's objects
receive and return, and the optional members the core may use (with their defaults), are declared
in :mod:`harness.api`; :mod:`harness.checks` checks a plugin against them; ``docs/plugins.md`` is the
author's guide.
"""

from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("harness")
hookimpl = pluggy.HookimplMarker("harness")


@hookspec
def harness_register_optimizers(register):
    """Register trajectory optimizers.

    Parameters
    ----------
    register : callable
        ``register(name, factory)``; ``factory(**params)`` returns an object with
        ``solve(problem, init=None) -> harness.api.OptimizerResult`` (see :class:`harness.api.Optimizer`;
        ``harness.checks.check_optimizer``).
    """


@hookspec
def harness_register_features(register):
    """Register goal feature extractors.

    Parameters
    ----------
    register : callable
        ``register(name, factory)``; ``factory(**params)`` returns an object with
        ``columns`` (tuple of column names, none of them reserved: a feature declaring an outcome
        column such as ``cost`` is refused) and
        ``compute(context: harness.api.FeatureContext) -> dict[str, numpy.ndarray]``
        (``harness.checks.check_feature``).
    """


@hookspec
def harness_register_learners(register):
    """Register learners and baselines (a baseline is a learner without variants).

    Parameters
    ----------
    register : callable
        ``register(name, factory)``; ``factory(variant=..., **params)`` returns a
        :class:`harness.api.Learner` (``harness.checks.check_learner``).
    """
