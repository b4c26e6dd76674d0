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
:func:`share_figures` queues the matplotlib figures there too, behind the pictures, and the
driver draws from the other end of the list those the child has not started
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

    from harness.report.figures import render_figures

    global _FIGURE_ARGUMENTS
    if _FIGURE_ARGUMENTS is None or _FIGURE_ARGUMENTS[0] != token:
        _FIGURE_ARGUMENTS = (token, pickle.loads(arguments))
    experiments, board, runs, polar_situation = _FIGURE_ARGUMENTS[1]
    return render_figures(experiments, board, runs, polar_situation, only=(name,)).get(name)


class SharedFigures:
    """Figures drawn from both ends of one list: the render process takes them from the first on,
    in its queue behind any picture still being drawn; :meth:`collect` draws here, from the last
    one back, every figure the render process has not started, and waits for the others."""

    def __init__(self, names: list[str], futures: list[Future]):
        self.names, self.futures = names, futures
        self.drawn_here: list[str] = []

    def collect(self, draw: Callable[[str], bytes | None]) -> dict[str, bytes]:
        """``{name: PNG}`` of every figure drawn, in the list's order; ``draw(name)`` draws one here."""
        here: dict[str, bytes | None] = {}
        for name, future in zip(reversed(self.names), reversed(self.futures)):
            if future.cancel():  # still queued: the render process has not taken it
                here[name] = draw(name)
                self.drawn_here.append(name)
        out = {}
        for name, future in zip(self.names, self.futures):
            png = here[name] if name in here else future.result()
            if png is not None:
                out[name] = png
        return out


def share_figures(experiments, board, runs, polar_situation, names) -> SharedFigures | None:
    """The figures ``names`` of :func:`harness.report.figures.render_figures`, shared between the
    child process of the enclosing :func:`render_process` and the caller (:class:`SharedFigures`),
    or ``None`` without one: then the caller draws them all. The arguments are pickled here and
    now, once (the caller may change ``board`` later); only ``board["experiments"]`` is read, and
    only replication 0 of ``runs``, as render_figures itself keeps."""
    import pickle
    import uuid

    pool = _POOL.get()
    if pool is None:
        return None
    if runs is not None and "replication" in runs.columns:
        runs = runs[runs["replication"] == 0]
    arguments = pickle.dumps((experiments, {"experiments": board["experiments"]}, runs, polar_situation),
                             protocol=pickle.HIGHEST_PROTOCOL)
    token = uuid.uuid4().hex
    names = list(names)
    return SharedFigures(names, [pool.submit(_figure_png, token, arguments, name) for name in names])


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

    def done(self) -> bool:
        """Whether every image is drawn (reading one would not wait)."""
        return all(f.done() for f in self._futures.values())
