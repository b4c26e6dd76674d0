"""The report's pictures drawn while the outputs are written (harness/offload.py): write_outputs
waits for a picture only when it reads it, records the pictures' drawing time as the stage
``renders``, and a picture that fails to draw costs no output written before it."""

from __future__ import annotations

import json
import threading
from concurrent.futures import Future

import pytest

from harness.offload import PendingImages, submit_png
from harness.report import write_outputs
from tests.helpers import make_suite, runs_table

PNG = b"\x89PNG\r\n\x1a\nnot-really-an-image"


def _later(value: bytes | BaseException, release: threading.Event) -> Future:
    """A future finished from another thread once ``release`` is set (a picture still drawing)."""
    future: Future = Future()

    def finish():
        release.wait(30)
        if isinstance(value, BaseException):
            future.set_exception(value)
        else:
            future.set_result(value)

    threading.Thread(target=finish, daemon=True).start()
    return future


def test_names_are_known_at_once_and_reading_waits_for_the_picture():
    release = threading.Event()
    images = PendingImages()
    images.add("fig7_main.png", _later(PNG, release))
    assert "fig7_main.png" in images and list(images) == ["fig7_main.png"]  # no waiting for names
    assert not images._futures["fig7_main.png"].done()
    release.set()
    assert images["fig7_main.png"] == PNG and dict(images) == {"fig7_main.png": PNG}
    assert images.wall_s >= 0.0


def test_write_outputs_records_the_drawing_time_as_the_renders_stage(tmp_path, tables, main_experiment, dataset):
    suite, path = make_suite(tmp_path)
    release = threading.Event()
    images = PendingImages()
    images.add("fig7_main.png", _later(PNG, release))
    release.set()
    out = tmp_path / "run"
    board = write_outputs(out, suite, path, [main_experiment], runs_table(*tables.values()), None,
                          dict(dataset, stages_s={"experience": 1.0}), figures=False, extra_images=images)
    assert (out / "figures" / "fig7_main.png").read_bytes() == PNG
    written = json.loads((out / "leaderboard.json").read_text())
    assert written["dataset"]["stages_s"] == board["dataset"]["stages_s"]
    assert written["dataset"]["stages_s"]["renders"] == round(images.wall_s, 2)
    assert written["dataset"]["stages_s"]["experience"] == 1.0


def test_a_picture_that_fails_loses_no_leaderboard(tmp_path, tables, main_experiment, dataset):
    suite, path = make_suite(tmp_path)
    release = threading.Event()
    images = PendingImages()
    images.add("fig7_main.png", _later(RuntimeError("pybullet died"), release))
    release.set()
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="pybullet died"):
        write_outputs(out, suite, path, [main_experiment], runs_table(*tables.values()), None, dataset,
                      figures=False, extra_images=images)
    assert json.loads((out / "leaderboard.json").read_text())["experiments"]  # written before the wait
    assert (out / "choices.csv").exists()


def test_outside_a_render_process_a_picture_is_drawn_at_once():
    """Without render_process() submit_png draws in this process; a failure is raised on reading."""
    future = submit_png(object(), object(), object(), 8, 8)  # not a picture: drawing raises
    assert future.done() and future.exception() is not None
