"""The report's pictures drawn in a child process, so their memory never adds to the driver's.

pybullet's TinyRenderer keeps the visual meshes of every robot body it draws: about 50 MB per
Panda (measured: one robot 263 MiB peak, twelve 802 MiB, in a process holding 144 MiB before), and
the Fig. 4 picture draws one robot per goal. In the driver, which by then holds the experience,
the features and the fitted learners, that came on top of everything else and set the run's peak
memory. Inside :func:`render_process`, :func:`render_picture` sends each picture to one spawned
child process instead (it imports numpy, the robot model and pybullet, nothing else), and the
memory goes back to the system when the block ends. Outside the block it draws in-process.

:func:`submit_png` hands a picture over and returns at once, so the driver goes on (the run writes
its leaderboard and draws the matplotlib figures meanwhile, docs/design.md §3); a
:class:`PendingImages` holds the PNGs by name and waits for one only when it is read.
:func:`share_figures` hands the matplotlib figures there too, one at a time once the pictures are
drawn, while the driver draws from the other end of the list those the child has not taken
(:class:`SharedFigures`), so neither process waits while the other still has figures to draw.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Future

_POOL: contextvars.ContextVar = contextvars.ContextVar("harness_render_pool", default=None)


@contextlib.contextmanager
def render_process() -> Iterator[None]:
    """Pictures drawn with :func:`render_picture` inside this block go to one child process."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        token = _POOL.set(pool)
        try:
            yield
        finally:
            _POOL.reset(token)


def _draw(picture, situation, width: int, height: int):
    """In the child: the robot model is rebuilt from its name (cached per process)."""
    from harness.quiet import import_pybullet_quietly

    import_pybullet_quietly()
    from harness.report.pictures import render_picture as draw
    from harness.world.robot import load_robot

    return draw(picture, situation, load_robot(situation.robot), width, height)


def render_picture(picture, situation, robot, width: int = 960, height: int = 720):
    """:func:`harness.report.pictures.render_picture`, in the child process of the enclosing
    :func:`render_process` if there is one (``robot`` is then the situation's, by name)."""
    pool = _POOL.get()
    if pool is None:
        from harness.report.pictures import render_picture as draw

        return draw(picture, situation, robot, width, height)
    return pool.submit(_draw, picture, situation, width, height).result()


def _draw_png(picture, situation, width: int, height: int) -> bytes:
    """In the child: the picture drawn and encoded (the PNG encoder's time stays there too)."""
    from harness.report.render import to_png

    return to_png(_draw(picture, situation, width, height))


def submit_png(picture, situation, robot, width: int = 960, height: int = 720) -> Future:
    """The PNG of :func:`render_picture`, as a future: drawn in the child process of the enclosing
    :func:`render_process`, else here and now (an already finished future)."""
    pool = _POOL.get()
    if pool is not None:
        return pool.submit(_draw_png, picture, situation, width, height)
    from harness.report.pictures import render_picture as draw
    from harness.report.render import to_png

    done: Future = Future()
    try:
        done.set_result(to_png(draw(picture, situation, robot, width, height)))
    except Exception as exc:  # noqa: BLE001 - raised where the image is read, as from the child
        done.set_exception(exc)
    return done


# in the render process: the unpickled arguments of the figures being shared, by their token (each
# task carries the pickled bytes, since any of them may be the first the process gets)
_FIGURE_ARGUMENTS: tuple[str, tuple] | None = None


def _figure_png(token: str, arguments: bytes, name: str) -> bytes | None:
    """In the child: one figure of :func:`harness.report.figures.render_figures` (``None`` when its
    data does not exist), the arguments unpickled once per :func:`share_figures` call."""
    import pickle

    from harness.report.figures import render_figure

    global _FIGURE_ARGUMENTS
    if _FIGURE_ARGUMENTS is None or _FIGURE_ARGUMENTS[0] != token:
        _FIGURE_ARGUMENTS = (token, pickle.loads(arguments))
    return render_figure(name, *_FIGURE_ARGUMENTS[1])


class SharedFigures:
    """Figures drawn from both ends of one list by the render process and the caller.

    A thread of the caller's hands the render process one figure at a time from the first on,
    once ``after`` (the pictures still being drawn there) is done: a figure queued behind them
    would only wait. :meth:`collect` draws here, from the last one back, every figure that thread
    has not taken, then waits for the one in flight. A figure the render process fails to draw
    (it died, say) is drawn here too, so the outputs never depend on it.
    """

    def __init__(self, pool, token: str, arguments: bytes, names: list[str], after=()):
        import threading

        self.names = list(names)
        self.drawn_there: list[str] = []  # in the order the render process finished them
        self.drawn_here: list[str] = []
        self._pool, self._token, self._arguments = pool, token, arguments
        self._front, self._back = 0, len(self.names) - 1  # next for the render process / for here
        self._pngs: dict[str, bytes | None] = {}
        self._lock = threading.Lock()
        self._after = list(after)
        self._taken = threading.Event()  # collect() has taken every figure left: stop waiting
        self._feeder = threading.Thread(target=self._feed, name="harness-shared-figures", daemon=True)
        self._feeder.start()

    def _take_front(self) -> str | None:
        with self._lock:
            if self._front > self._back:
                return None
            self._front += 1
            return self.names[self._front - 1]

    def _take_back(self) -> str | None:
        with self._lock:
            if self._back < self._front:
                return None
            self._back -= 1
            return self.names[self._back + 1]

    def _feed(self) -> None:
        import concurrent.futures

        pending = self._after
        while pending and not self._taken.is_set():  # the pictures first, unless nothing is left
            pending = list(concurrent.futures.wait(pending, timeout=0.05).not_done)
        while (name := self._take_front()) is not None:
            try:
                png = self._pool.submit(_figure_png, self._token, self._arguments, name).result()
            except Exception:  # noqa: BLE001 - drawn here instead (collect), never lost
                return
            self._pngs[name] = png
            self.drawn_there.append(name)

    def collect(self, draw: Callable[[str], bytes | None]) -> dict[str, bytes]:
        """``{name: PNG}`` of every figure drawn, in the list's order; ``draw(name)`` draws one here."""
        while (name := self._take_back()) is not None:
            self._pngs[name] = draw(name)
            self.drawn_here.append(name)
        self._taken.set()
        self._feeder.join()  # the figure in flight, if any (not the pictures: the caller waits for those)
        for name in self.names:
            if name not in self._pngs:  # the render process failed on it
                self._pngs[name] = draw(name)
                self.drawn_here.append(name)
        return {name: self._pngs[name] for name in self.names if self._pngs[name] is not None}


def share_figures(experiments, board, runs, polar_situation, names, after=()) -> SharedFigures | None:
    """The figures ``names`` of :func:`harness.report.figures.render_figures`, shared between the
    child process of the enclosing :func:`render_process`, once the futures ``after`` are done,
    and the caller (:class:`SharedFigures`), or ``None`` without one: then the caller draws them
    all. The arguments are pickled here and now, once (the caller may change ``board`` later):
    only what the figures read, ``board["experiments"]`` and :func:`~harness.report.figures.
    figure_runs`."""
    import pickle
    import uuid

    from harness.report.figures import figure_runs  # matplotlib: imported by the caller already

    pool = _POOL.get()
    if pool is None:
        return None
    arguments = pickle.dumps((experiments, {"experiments": board["experiments"]}, figure_runs(runs), polar_situation),
                             protocol=pickle.HIGHEST_PROTOCOL)
    return SharedFigures(pool, uuid.uuid4().hex, arguments, names, after)


class PendingImages(Mapping):
    """PNG bytes by file name, each from a :func:`submit_png` future: the names are known at once,
    reading an image waits for it. ``wall_s``: from the first submission until the last image was
    ready (the pictures' own drawing time, whatever the driver did meanwhile)."""

    def __init__(self):
        self._futures: dict[str, Future] = {}  # filled by add(), which also notes when each is done
        self._started = time.monotonic()
        self._finished = self._started

    def add(self, name: str, future: Future) -> None:
        if not self._futures:
            self._started = time.monotonic()
        future.add_done_callback(self._note_done)
        self._futures[name] = future

    def _note_done(self, _future: Future) -> None:
        self._finished = max(self._finished, time.monotonic())

    @property
    def wall_s(self) -> float:
        for f in self._futures.values():
            f.result()
        return max(0.0, self._finished - self._started)

    def __getitem__(self, name: str) -> bytes:
        return self._futures[name].result()

    def __contains__(self, name: object) -> bool:  # Mapping's own would read (and wait for) the image
        return name in self._futures

    def __iter__(self):
        return iter(self._futures)

    def __len__(self) -> int:
        return len(self._futures)

    def futures(self) -> list[Future]:
        """The images' futures (to wait for them all without reading one)."""
        return list(self._futures.values())

    def done(self) -> bool:
        """Whether every image is drawn (reading one would not wait)."""
        return all(f.done() for f in self._futures.values())
