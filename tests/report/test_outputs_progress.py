"""No silent wait at the end of a run (issue 19 item 4): writing the outputs is a stage of its own,
counted in the files written, with the figures and the pictures named while they are waited for."""

from __future__ import annotations

import io
import threading
from concurrent.futures import Future

from harness.offload import PendingImages
from harness.progress import StageProgress, current_stage
from harness.report import write_outputs
from tests.helpers import make_suite, runs_table

PNG = b"\x89PNG\r\n\x1a\nnot-really-an-image"


def test_the_outputs_stage_counts_every_file_written(tmp_path, tables, main_experiment, dataset):
    suite, path = make_suite(tmp_path)
    out, run = io.StringIO(), tmp_path / "run"
    with StageProgress("outputs", unit="files", stream=out, interval_s=0) as progress, current_stage(progress):
        write_outputs(run, suite, path, [main_experiment], runs_table(*tables.values()), None, dataset, figures=False)
    written = sorted(p.name for p in run.rglob("*") if p.is_file())
    assert {"leaderboard.json", "choices.csv", "report.html", "ompl.log"} <= set(written)
    assert progress.count == len(written)
    lines = out.getvalue().splitlines()
    assert lines[-1].startswith(f"outputs: {len(written)} files;")
    assert any("(leaderboard.json)" in line for line in lines)  # each file named as it is written


def test_a_wait_for_the_pictures_is_named_and_comes_after_every_table(tmp_path, tables, main_experiment, dataset):
    """The tables and the OMPL log are written before the first wait, so a picture that takes
    long (or fails) holds up only the report that embeds it."""
    suite, path = make_suite(tmp_path)
    release, waited = threading.Event(), []
    future: Future = Future()
    images = PendingImages()
    images.add("fig7_main.png", future)
    out, run = io.StringIO(), tmp_path / "run"

    def draw_when_waited_for():
        release.wait(30)
        waited.append(sorted(p.name for p in run.iterdir() if p.is_file()))
        future.set_result(PNG)

    threading.Thread(target=draw_when_waited_for, daemon=True).start()
    with StageProgress("outputs", unit="files", stream=out, interval_s=0) as progress, current_stage(progress):
        real_advance = progress.advance

        def advance(n=1, note=""):
            real_advance(n, note)
            if note == "pictures":
                release.set()

        progress.advance = advance
        write_outputs(run, suite, path, [main_experiment], runs_table(*tables.values()), None,
                      dict(dataset, stages_s={"experience": 1.0}), figures=False, extra_images=images)
    assert {"leaderboard.json", "choices.csv", "runs.csv", "ompl.log"} <= set(waited[0])
    # leaderboard.json is written again with the pictures' drawing time: still one file
    assert progress.count == sum(p.is_file() for p in run.rglob("*"))
    assert "report.html" not in waited[0]
    assert any("(pictures)" in line for line in out.getvalue().splitlines())
    assert (run / "figures" / "fig7_main.png").read_bytes() == PNG


def _report_figures(run) -> list[str]:
    import re

    return re.findall(r"<figure id='([^']+)'>", (run / "report.html").read_text("utf-8"))


def _figures_alone_and_shared(tmp_path, tables, main_experiment, dataset, monkeypatch, keep_busy: bool,
                              picture: Future | None = None, on_share=None):
    """The figure files of write_outputs drawn by the driver alone, and shared with a render
    process that is idle or (``keep_busy``) busy with another task until the driver has taken
    every figure but the one handed to it; ``picture``: the report's picture, still being drawn.
    Returns both sets of files and the share (names, drawn_there, drawn_here)."""
    import threading
    import time

    import harness.report.write as write
    from harness.offload import _POOL, render_process
    from tests.helpers import wait_for_file

    suite, path = make_suite(tmp_path)
    runs = runs_table(*tables.values())
    write_outputs(tmp_path / "alone", suite, path, [main_experiment], runs, None, dataset)
    shares, flag = [], tmp_path / "release"
    real_share = write.share_figures

    def release_when_the_driver_has_its_share(shared):
        # the first figure is in the child's queue behind the busy task; the driver takes the rest
        deadline = time.monotonic() + 60
        while len(shared.drawn_here) < len(shared.names) - 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        flag.touch()

    def share(*args, **kwargs):
        shared = real_share(*args, **kwargs)
        shares.append(shared)
        if keep_busy:
            threading.Thread(target=release_when_the_driver_has_its_share, args=(shared,), daemon=True).start()
        if on_share is not None:
            on_share(shared)
        return shared

    monkeypatch.setattr(write, "share_figures", share)
    if picture is None:
        picture = Future()
        picture.set_result(PNG)
    pictures = PendingImages()
    pictures.add("fig7_main.png", picture)
    with render_process():
        _POOL.get().submit(time.sleep, 0.0).result()  # the child started (its imports are not the test's)
        busy = _POOL.get().submit(wait_for_file, str(flag)) if keep_busy else None
        write_outputs(tmp_path / "split", suite, path, [main_experiment], runs, None, dataset, extra_images=pictures)
        assert busy is None or busy.result() is True
    alone = {p.name: p.read_bytes() for p in (tmp_path / "alone" / "figures").iterdir()}
    split = {p.name: p.read_bytes() for p in (tmp_path / "split" / "figures").iterdir()}
    assert split.pop("fig7_main.png") == PNG
    # the report shows the figures in render_figures' order whoever drew them (the pictures after)
    assert _report_figures(tmp_path / "split") == _report_figures(tmp_path / "alone") + ["fig7_main.png"]
    assert len(shares) == 1 and shares[0] is not None
    shared = shares[0]
    assert sorted(shared.drawn_there + shared.drawn_here) == sorted(shared.names)  # each once
    return alone, split, shared


def test_a_busy_render_process_leaves_the_figures_to_the_driver(tmp_path, tables, main_experiment, dataset,
                                                                monkeypatch):
    """While the render process is busy, the driver draws, from the last one back, every figure
    but the one handed to it: the same files, byte for byte, as when the driver draws them all."""
    alone, split, shared = _figures_alone_and_shared(tmp_path, tables, main_experiment, dataset,
                                                     monkeypatch, keep_busy=True)
    assert split == alone and len(alone) >= 4
    assert shared.drawn_there == shared.names[:1]
    assert shared.drawn_here == list(reversed(shared.names[1:]))


def test_an_idle_render_process_draws_the_first_figures_while_the_driver_writes_the_tables(
        tmp_path, tables, main_experiment, dataset, monkeypatch):
    """With the pictures drawn already (a suite of several replications submits them early), the
    render process is handed the figures from the first one on while the driver writes the
    tables, and the driver draws from the last one back what is left: every figure once, in one
    of the two processes, and the same files, byte for byte, as when the driver draws them all."""
    alone, split, shared = _figures_alone_and_shared(tmp_path, tables, main_experiment, dataset,
                                                     monkeypatch, keep_busy=False)
    assert split == alone
    assert shared.names[0] == "paired_main.png"  # the largest figure goes to the child first
    there = shared.drawn_there
    assert there and there == shared.names[:len(there)]  # the child's share is a prefix of the list
    assert shared.drawn_here == list(reversed(shared.names[len(there):]))


def test_no_figure_is_handed_to_the_render_process_before_its_pictures_are_done(
        tmp_path, tables, main_experiment, dataset, monkeypatch):
    """A figure queued behind pictures still being drawn would only wait there: the driver draws
    what it can meanwhile, and the render process gets figures only once the pictures are done."""
    import threading
    import time

    from harness.offload import SharedFigures

    picture: Future = Future()
    handed, real_feed = [], SharedFigures._feed

    def feed(self):
        pool_submit = self._pool.submit

        def submit(*args):
            handed.append(picture.done())
            return pool_submit(*args)

        self._pool = type("Pool", (), {"submit": staticmethod(submit)})()
        real_feed(self)

    monkeypatch.setattr(SharedFigures, "_feed", feed)

    def finish_the_picture_late():
        time.sleep(1.0)
        picture.set_result(PNG)

    alone, split, shared = _figures_alone_and_shared(
        tmp_path, tables, main_experiment, dataset, monkeypatch, keep_busy=False, picture=picture,
        on_share=lambda shared: threading.Thread(target=finish_the_picture_late, daemon=True).start())
    assert split == alone
    assert all(handed) and len(handed) == len(shared.drawn_there)
    assert len(shared.drawn_here) >= 2  # the driver did not wait for the picture to draw


def test_render_figures_draws_in_the_order_of_figure_names(tables, main_experiment, dataset):
    """The shared list is render_figures' own order (the report shows them so) and every name in it."""
    from harness.report.figures import figure_names, render_figures
    from harness.report.leaderboard import build_leaderboard

    board = build_leaderboard("s", [main_experiment], dataset, n_boot=50, seed=0)
    drawn = render_figures([main_experiment], board, runs_table(*tables.values()), None)
    names = figure_names([main_experiment])
    assert len(drawn) >= 3 and list(drawn) == [n for n in names if n in drawn]


def test_a_figure_the_render_process_fails_on_is_drawn_by_the_driver(tmp_path, tables, main_experiment, dataset,
                                                                     monkeypatch):
    """A render process that dies (here: every task fails) costs the figures nothing."""
    from harness.offload import SharedFigures

    real_feed = SharedFigures._feed

    def feed(self):
        def submit(*args):
            failed: Future = Future()
            failed.set_exception(RuntimeError("the render process died"))
            return failed

        self._pool = type("Pool", (), {"submit": staticmethod(submit)})()
        real_feed(self)

    monkeypatch.setattr(SharedFigures, "_feed", feed)
    alone, split, shared = _figures_alone_and_shared(tmp_path, tables, main_experiment, dataset, monkeypatch,
                                                     keep_busy=False)
    assert split == alone
    assert shared.drawn_there == [] and sorted(shared.drawn_here) == sorted(shared.names)


def test_the_figures_do_not_wait_for_a_picture_that_is_still_being_drawn(tmp_path, tables, main_experiment,
                                                                         dataset, monkeypatch):
    """With every figure drawn by the driver, collecting them does not wait for the pictures (the
    caller waits for those itself, under their own name on the terminal)."""
    import threading
    import time

    import harness.report.write as write
    from harness.offload import SharedFigures

    picture: Future = Future()
    waited = []
    real_collect = SharedFigures.collect

    def collect(self, draw):
        t0 = time.monotonic()
        out = real_collect(self, draw)
        waited.append((time.monotonic() - t0, picture.done()))
        if not picture.done():
            picture.set_result(PNG)  # drawn only now: a collect that waited for it would hang
        return out

    monkeypatch.setattr(SharedFigures, "collect", collect)
    # the picture is done only after collect() returns; should collect wait for it, this ends the wait
    threading.Timer(10.0, lambda: picture.done() or picture.set_result(PNG)).start()
    suite, path = make_suite(tmp_path)
    pictures = PendingImages()
    pictures.add("fig7_main.png", picture)
    from harness.offload import render_process

    with render_process():
        write.write_outputs(tmp_path / "run", suite, path, [main_experiment], runs_table(*tables.values()), None,
                            dataset, extra_images=pictures)
    [(seconds, picture_done)] = waited
    assert not picture_done and seconds < 10
