"""Run-directory outputs: leaderboards, figures, the HTML report, compare, OMPL export (docs/design.md §6).

``write_outputs`` is imported lazily so that ``harness compare`` does not pay for matplotlib.
"""

from __future__ import annotations

from typing import Any

__all__ = ["write_outputs", "compare_leaderboards", "compare_command"]


def __getattr__(name: str) -> Any:
    if name == "write_outputs":
        from harness.report.write import write_outputs

        return write_outputs
    if name in ("compare_leaderboards", "compare_command"):
        from harness.report import compare

        return getattr(compare, name)
    raise AttributeError(f"module 'harness.report' has no attribute {name!r}")
