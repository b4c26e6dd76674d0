"""goalset-harness: learning which goal to initialise a trajectory optimizer with.

Reproduces Dragan, Gordon & Srinivasa, "Learning from Experience in Manipulation Planning:
Setting the Right Goals" (ISRR 2011) as a plugin-based benchmark harness.
"""

from harness.hookspecs import hookimpl

__version__ = "0.1.0"

__all__ = ["__version__", "hookimpl"]
