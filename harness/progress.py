"""Progress of the long stages: a rich bar on a terminal, plain log lines otherwise.

On a terminal the bar redraws in place (done/total, rate, ETA and the stage's own counters).
Without one (CI, a pipe, a log file) nothing redraws: one line every ``interval_s`` seconds goes to
stderr, so logs stay readable and ``--json`` output on stdout is never mixed with progress. Every
display ends with one summary line (unless disabled).

* :class:`ExperienceProgress` — optimizer runs (cache hits, computed, failed, runs/s);
* :class:`StageProgress` — any stage counted in steps: goal sets solved, learner fits of the
  methods' validation searches, pictures rendered;
* :class:`Waiting` — a wait whose length is unknown (kernels compiling): silent if it ends within
  ``after_s``, then one line saying what it waits for, and the elapsed time while it lasts.

Code that cannot be handed a display (the methods' fits deep in :mod:`harness.evaluation`) calls
:func:`advance`, which ticks the :class:`StageProgress` that the pipeline made current with
:func:`current_stage`; without one it does nothing.
"""

from __future__ import annotations

import contextlib
import contextvars
import sys
import threading
import time
from collections import Counter
from typing import TYPE_CHECKING, Iterator, TextIO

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


class _Display:
    """Bar on a terminal, a log line every ``interval_s`` otherwise, a summary at the end.

    Subclasses say what the numbers are: :meth:`done`, :meth:`rate`, :meth:`line`, :meth:`summary`,
    and the extra bar columns (:meth:`_columns`, :meth:`_fields`).
    """

    def __init__(self, total: int | None, enabled: bool | None, stream: TextIO | None, interval_s: float,
                 label: str):
        self.total = None if total is None else int(total)
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self.interval_s = interval_s
        self._t0 = time.monotonic()
        self._last_line = self._t0
        isatty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.mode = "off" if enabled is False else ("bar" if isatty else "log")
        self._bar = None
        self._task = None

    # -- what subclasses define --------------------------------------------------------------
    @property
    def done(self) -> int:
        raise NotImplementedError

    def rate(self) -> float:
        el = self.elapsed()
        return self.done / el if el > 0 else 0.0

    def line(self) -> str:
        raise NotImplementedError

    def summary(self) -> str:
        raise NotImplementedError

    def _columns(self) -> list:
        return []

    def _fields(self) -> dict:
        return {"eta": _fmt_eta(self.eta())}

    # -- shared ------------------------------------------------------------------------------
    def elapsed(self) -> float:
        return time.monotonic() - self._t0

    def eta(self) -> float | None:
        if self.total is None:
            return None
        remaining = self.total - self.done
        if remaining <= 0:
            return 0.0
        rate = self.rate()
        return remaining / rate if rate > 0 else None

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

            counts = [BarColumn(), MofNCompleteColumn()] if self.total is not None else [
                TextColumn("{task.completed:.0f}")]
            self._bar = Progress(
                TextColumn(f"[bold]{self.label}"), *counts, *self._columns(), TimeElapsedColumn(),
                console=Console(file=self.stream), transient=False,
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
            print(self.interrupted(), file=self.stream, flush=True)
        elif exc_type is None and self.summary():
            print(self.summary(), file=self.stream, flush=True)

    def interrupted(self) -> str:
        return f"{self.label}: interrupted after {self.done}{'' if self.total is None else f'/{self.total}'}"


class ExperienceProgress(_Display):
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
        super().__init__(total, enabled, stream, interval_s, label)
        self.cached_runs = 0
        self.computed_runs = 0
        self.statuses: Counter[str] = Counter()

    # -- counting ----------------------------------------------------------------------------
    @property
    def done(self) -> int:
        return self.cached_runs + self.computed_runs

    @property
    def failed(self) -> int:
        return sum(n for s, n in self.statuses.items() if s in FAILED_STATUSES)

    def rate(self) -> float:
        """Computed runs per second (cache hits cost nothing and are not counted)."""
        el = self.elapsed()
        return self.computed_runs / el if el > 0 else 0.0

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

    def _columns(self) -> list:
        from rich.progress import TextColumn

        return [TextColumn("{task.fields[rate]}"), TextColumn("ETA {task.fields[eta]}"),
                TextColumn("cache hits {task.fields[cached]}"), TextColumn("failed {task.fields[failed]}")]

    def _fields(self) -> dict:
        return {"rate": f"{self.rate():.1f} runs/s", "eta": _fmt_eta(self.eta()),
                "cached": self.cached_runs, "failed": self.failed}

    def interrupted(self) -> str:
        return (f"{self.label}: interrupted after {self.done}/{self.total} runs; the "
                f"{self.computed_runs} finished runs are committed")

    def summary(self) -> str:
        fails = {s: n for s, n in sorted(self.statuses.items()) if s in FAILED_STATUSES}
        failures = ", ".join(f"{s} {n}" for s, n in fails.items()) or "none"
        rate = f", {self.rate():.1f} runs/s" if self.computed_runs else ""
        return (f"{self.label}: {self.done} runs ({self.computed_runs} computed, {self.cached_runs} cached), "
                f"failures: {failures}; {self.elapsed():.1f} s{rate}")


class StageProgress(_Display):
    """A stage counted in ``unit`` (goal sets, fits, pictures); ``total`` may be unknown (``None``).

    ``advance(n, note)`` counts ``n`` more; ``note`` (e.g. the method being fitted) shows beside
    the bar and in the log lines.
    """

    def __init__(self, label: str, total: int | None = None, unit: str = "steps", enabled: bool | None = None,
                 stream: TextIO | None = None, interval_s: float = 5.0):
        super().__init__(total, enabled, stream, interval_s, label)
        self.unit = unit
        self.count = 0
        self.note = ""

    @property
    def done(self) -> int:
        return self.count

    def advance(self, n: int = 1, note: str = "") -> None:
        self.count += int(n)
        self.note = note or self.note
        self._update()

    def line(self) -> str:
        of = "" if self.total is None else f"/{self.total}"
        eta = "" if self.total is None else f", ETA {_fmt_eta(self.eta())}"
        note = f" ({self.note})" if self.note else ""
        return f"{self.label}: {self.count}{of} {self.unit}{note}, {self.rate():.1f} {self.unit}/s{eta}"

    def _columns(self) -> list:
        from rich.progress import TextColumn

        eta = [TextColumn("ETA {task.fields[eta]}")] if self.total is not None else []
        return [TextColumn(f"{{task.fields[rate]}} {self.unit}/s"), *eta, TextColumn("{task.fields[note]}")]

    def _fields(self) -> dict:
        return {"rate": f"{self.rate():.1f}", "eta": _fmt_eta(self.eta()), "note": self.note}

    def summary(self) -> str:
        """The closing line; none for a stage of unknown size that had nothing to do (all cached)."""
        if self.total is None and not self.count:
            return ""
        return f"{self.label}: {self.count} {self.unit}; {self.elapsed():.1f} s"


_CURRENT: contextvars.ContextVar[StageProgress | None] = contextvars.ContextVar("harness_stage", default=None)


@contextlib.contextmanager
def current_stage(progress: StageProgress) -> Iterator[StageProgress]:
    """Make ``progress`` the one :func:`advance` ticks, for the duration of the block."""
    token = _CURRENT.set(progress)
    try:
        yield progress
    finally:
        _CURRENT.reset(token)


def advance(n: int = 1, note: str = "") -> None:
    """Tick the current stage's progress (see :func:`current_stage`); nothing if there is none."""
    progress = _CURRENT.get()
    if progress is not None:
        progress.advance(n, note)


class Waiting:
    """A wait of unknown length: nothing if it is over within ``after_s``; else ``message`` once,
    then (on a terminal) the elapsed seconds redrawn, or (in a log) a line every ``interval_s``,
    and at the end ``"<label>: done after N s"``."""

    def __init__(self, label: str, message: str, after_s: float = 3.0, interval_s: float = 10.0,
                 stream: TextIO | None = None, enabled: bool | None = None):
        self.label, self.message = label, message
        self.after_s, self.interval_s = after_s, interval_s
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled is not False
        self.shown = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="harness-waiting")
        self._t0 = time.monotonic()

    def _watch(self) -> None:
        if self._stop.wait(self.after_s):
            return
        self.shown = True
        isatty = bool(getattr(self.stream, "isatty", lambda: False)())
        print(f"{self.label}: {self.message}", file=self.stream, flush=True)
        step = 1.0 if isatty else self.interval_s
        while not self._stop.wait(step):
            elapsed = time.monotonic() - self._t0
            if isatty:
                print(f"\r{self.label}: {elapsed:.0f} s", end="", file=self.stream, flush=True)
            else:
                print(f"{self.label}: still waiting, {elapsed:.0f} s", file=self.stream, flush=True)
        if isatty:
            print("\r", end="", file=self.stream, flush=True)

    def __enter__(self) -> Self:
        self._t0 = time.monotonic()
        if self.enabled:
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self.enabled:
            self._thread.join()
        if self.shown:
            print(f"{self.label}: done after {time.monotonic() - self._t0:.1f} s", file=self.stream, flush=True)
