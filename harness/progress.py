"""Progress of the experience build: a rich bar on a terminal, plain log lines otherwise.

On a terminal the bar shows done/total, runs/s, ETA, cache hits and failures. Without one (CI, a
pipe, a log file) nothing redraws: one line every ``interval_s`` seconds goes to stderr, so logs
stay readable and ``--json`` output on stdout is never mixed with progress.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from typing import TYPE_CHECKING, TextIO

from harness.api import FAILED_STATUSES

if TYPE_CHECKING:
    from typing_extensions import Self


def _fmt_eta(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    seconds = round(seconds)
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    if seconds >= 60:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds}s"


class ExperienceProgress:
    """Counts finished runs and shows them.

    Parameters
    ----------
    total : int
        Runs in the workload (cached or not).
    enabled : bool or None
        ``None``: a bar on a terminal, log lines otherwise; ``True``: the same, also for tiny
        workloads; ``False``: show nothing.
    stream : file, default ``sys.stderr``
    interval_s : float
        Seconds between two plain log lines.
    """

    def __init__(self, total: int, enabled: bool | None = None, stream: TextIO | None = None,
                 interval_s: float = 5.0, label: str = "experience"):
        self.total = int(total)
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self.interval_s = interval_s
        self.cached_runs = 0
        self.computed_runs = 0
        self.statuses: Counter[str] = Counter()
        self._t0 = time.monotonic()
        self._last_line = self._t0
        isatty = bool(getattr(self.stream, "isatty", lambda: False)())
        if enabled is False:
            self.mode = "off"
        else:
            self.mode = "bar" if isatty else "log"
        self._bar = None
        self._task = None

    # -- counting ----------------------------------------------------------------------------
    @property
    def done(self) -> int:
        return self.cached_runs + self.computed_runs

    @property
    def failed(self) -> int:
        return sum(n for s, n in self.statuses.items() if s in FAILED_STATUSES)

    def elapsed(self) -> float:
        return time.monotonic() - self._t0

    def rate(self) -> float:
        """Computed runs per second (cache hits cost nothing and are not counted)."""
        el = self.elapsed()
        return self.computed_runs / el if el > 0 else 0.0

    def eta(self) -> float | None:
        rate = self.rate()
        remaining = self.total - self.done
        if remaining <= 0:
            return 0.0
        return remaining / rate if rate > 0 else None

    def cached(self, status: str) -> None:
        """One run found in the cache (its stored status still counts in the failures)."""
        self.cached_runs += 1
        self.statuses[status] += 1
        self._update()

    def computed(self, status: str) -> None:
        self.computed_runs += 1
        self.statuses[status] += 1
        self._update()

    # -- display -----------------------------------------------------------------------------
    def line(self) -> str:
        return (f"{self.label}: {self.done}/{self.total} runs ({self.cached_runs} cached, "
                f"{self.computed_runs} computed, {self.failed} failed), {self.rate():.1f} runs/s, "
                f"ETA {_fmt_eta(self.eta())}")

    def _fields(self) -> dict:
        return {"rate": f"{self.rate():.1f} runs/s", "eta": _fmt_eta(self.eta()),
                "cached": self.cached_runs, "failed": self.failed}

    def _update(self) -> None:
        if self.mode == "bar" and self._bar is not None:
            self._bar.update(self._task, completed=self.done, **self._fields())
        elif self.mode == "log":
            now = time.monotonic()
            if now - self._last_line >= self.interval_s:
                self._last_line = now
                print(self.line(), file=self.stream, flush=True)

    def __enter__(self) -> Self:
        self._t0 = self._last_line = time.monotonic()
        if self.mode == "bar":
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._bar = Progress(
                TextColumn(f"[bold]{self.label}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[rate]}"), TextColumn("ETA {task.fields[eta]}"),
                TextColumn("cache hits {task.fields[cached]}"), TextColumn("failed {task.fields[failed]}"),
                TimeElapsedColumn(), console=Console(file=self.stream), transient=False,
            )
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=self.total, **self._fields())
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done, **self._fields())
            self._bar.stop()
            self._bar = None
        if self.mode == "off":
            return
        if exc_type is KeyboardInterrupt:
            print(f"{self.label}: interrupted after {self.done}/{self.total} runs; the "
                  f"{self.computed_runs} finished runs are committed", file=self.stream, flush=True)
        elif exc_type is None:
            print(self.summary(), file=self.stream, flush=True)

    def summary(self) -> str:
        fails = {s: n for s, n in sorted(self.statuses.items()) if s in FAILED_STATUSES}
        failures = ", ".join(f"{s} {n}" for s, n in fails.items()) or "none"
        rate = f", {self.rate():.1f} runs/s" if self.computed_runs else ""
        return (f"{self.label}: {self.done} runs ({self.computed_runs} computed, {self.cached_runs} cached), "
                f"failures: {failures}; {self.elapsed():.1f} s{rate}")
