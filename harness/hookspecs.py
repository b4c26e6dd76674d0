"""The plugin contract: pluggy markers and hook specifications.

A plugin is a module listed in the ``harness`` entry-point group of its distribution::

    [project.entry-points.harness]
    my_pkg = "my_pkg.plugin"

and implements one or more of the hooks below with ``@harness.hookimpl``. Each hook receives a
``register(name, factory)`` callback (the pattern of ``llm`` and datasette).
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
        ``solve(problem, init=None) -> harness.api.OptimizerResult`` (see :mod:`harness.api`).
    """


@hookspec
def harness_register_features(register):
    """Register goal feature extractors.

    Parameters
    ----------
    register : callable
        ``register(name, factory)``; ``factory(**params)`` returns an object with
        ``columns`` (tuple of column names) and
        ``compute(context: harness.api.FeatureContext) -> dict[str, numpy.ndarray]``.
    """


@hookspec
def harness_register_learners(register):
    """Register learners and baselines (a baseline is a learner without variants).

    Parameters
    ----------
    register : callable
        ``register(name, factory)``; ``factory(variant=..., **params)`` returns a
        :class:`harness.api.Learner`.
    """
