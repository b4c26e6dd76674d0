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


def test_the_paper_figures_are_drawn_in_the_render_process_once_its_pictures_are_done(
        tmp_path, tables, main_experiment, dataset, monkeypatch):
    """With the pictures drawn already (a suite of several replications submits them early), the
    render process draws the paper's figures while the driver writes the tables and draws the
    per-experiment ones: the same files, byte for byte, as when the driver draws them all."""
    import harness.report.write as write
    from harness.offload import render_process

    suite, path = make_suite(tmp_path)
    runs = runs_table(*tables.values())
    write_outputs(tmp_path / "alone", suite, path, [main_experiment], runs, None, dataset)
    offloaded = []
    real_submit = write.submit_figures

    def submit(*args):
        future = real_submit(*args)
        offloaded.append(future)
        return future

    monkeypatch.setattr(write, "submit_figures", submit)
    done: Future = Future()
    done.set_result(PNG)
    pictures = PendingImages()
    pictures.add("fig7_main.png", done)
    with render_process():
        write_outputs(tmp_path / "split", suite, path, [main_experiment], runs, None, dataset, extra_images=pictures)
    assert len(offloaded) == 1 and offloaded[0] is not None
    drawn_there = offloaded[0].result()
    assert drawn_there and set(drawn_there) <= {"fig9_left.png", "fig9_right.png", "fig8_similarity.png",
                                                "fig4_polar.png", "fig6_truncation.png"}
    alone = {p.name: p.read_bytes() for p in (tmp_path / "alone" / "figures").iterdir()}
    split = {p.name: p.read_bytes() for p in (tmp_path / "split" / "figures").iterdir()}
    assert split.pop("fig7_main.png") == PNG
    assert split == alone and len(alone) > len(drawn_there)
