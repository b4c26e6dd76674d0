"""Write a run directory (docs/design.md §6): leaderboards, tables, figures, report, OMPL log."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Mapping, Sequence

import pandas as pd

from harness.evaluation import ExperimentResult
from harness.offload import PendingImages, share_figures
from harness.progress import advance
from harness.report.leaderboard import build_leaderboard, leaderboard_frame, leaderboard_markdown


def _umask() -> int:
    """The process's umask. Linux shows it in /proc; elsewhere it can only be read by setting it,
    so it is set straight back (a thread creating a file in between would get 0o022)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _atomic_write(path: Path, data: bytes | str, *, counted: bool = True) -> None:
    """Write through a temp file and rename, so a reader never sees a half-written output.

    The file gets the mode an ordinary ``open(path, "w")`` would give it (0o666 less the process's
    umask, typically 0644): ``mkstemp`` creates its file 0600, which would hide a run's outputs from
    other users and from a web server. ``counted``: the file is one more of the run's outputs stage
    (``False`` for a file written again).
    """
    raw = data.encode("utf-8") if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if counted:  # one more file in the run's "outputs" stage, when there is one (harness.progress)
        advance(1, path.name)


def choices_frame(experiments: Sequence[ExperimentResult]) -> pd.DataFrame:
    """``choices.csv``: one row per (experiment, method, variant, test situation)."""
    parts = []
    for e in experiments:
        for m in e.methods:
            c = m.choices.copy()
            c.insert(0, "variant", m.variant or "")
            c.insert(0, "method", m.method)
            c.insert(0, "experiment", e.name)
            parts.append(c)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["experiment", "method", "variant"])


def _csv(frame: pd.DataFrame) -> str:
    return frame.to_csv(index=False, lineterminator="\n")


def _polar_situation(suite) -> str | None:
    if not suite.experiments:
        return None
    return f"{suite.experiments[0].test}/{suite.report.polar_situation}"


def _setup_lines(suite) -> list[str]:
    opt = suite.optimizer
    return [f"robot {suite.robot}",
            f"optimizer {opt.plugin} {json.dumps(opt.params, sort_keys=True, default=str)}",
            f"goal set: {suite.task.goal_set.yaw_samples} yaw samples"]


def write_outputs(out_dir: Path, suite, suite_path: str, experiments: list[ExperimentResult], runs: pd.DataFrame,
                  features: pd.DataFrame | None, dataset: dict, figures: bool = True,
                  extra_images: Mapping[str, bytes] | None = None, report_data=None) -> dict:
    """Write every output of docs/design.md §6 into ``out_dir`` and return the leaderboard dict.

    Files: ``leaderboard.json`` (schema 1, validated), ``leaderboard.md``, ``leaderboard.csv``,
    ``choices.csv``, ``runs.csv``, ``features.csv`` (when given), ``report.html`` (self-contained),
    ``figures/*.png`` (those whose data exists, plus ``extra_images``), ``ompl.log`` (and
    ``ompl/<experiment>.log`` for a multi-experiment suite). ``figures=False`` or the suite's
    ``report.figures: false`` skips the paper's figures (extra images are still written).
    ``report_data`` (:class:`harness.report.explore.ReportData`) adds the report's situation
    browser and 3-D view, the OMPL log's progress data and ``situations.json``.
    """
    from harness.report.html import render_html
    from harness.report.ompl import ompl_logs

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = suite.report
    board = build_leaderboard(suite.name, experiments, dataset, n_boot=report.bootstrap, seed=report.seed)
    draw_figures, polar = figures and report.figures, _polar_situation(suite)
    # with a render process, the figures are shared with it: it is handed them one at a time from
    # the first on once its pictures are done (queued behind them they would only wait), while
    # this process writes the tables and then draws, from the last back, those it has not taken
    # (the same PNGs, byte for byte; harness/offload.py)
    shared = None
    if draw_figures:
        # matplotlib: imported only to draw
        from harness.report.figures import figure_names, render_figure, render_figures

        # the render process pays ~0.8 s for its imports at its first figure, so it gets the
        # largest first: the paired win rates (a label per method pair; 1.4-1.6 s for fig9_main's
        # 18 rows, against ~0.2 s for a paper figure)
        order = figure_names(experiments)
        largest_first = sorted(order, key=lambda name: not name.startswith("paired_"))
        shared = share_figures(experiments, board, runs, polar, largest_first,
                               after=extra_images.futures() if isinstance(extra_images, PendingImages) else ())
    _atomic_write(out / "leaderboard.json", json.dumps(board, indent=2) + "\n")
    _atomic_write(out / "leaderboard.md", leaderboard_markdown(board))
    _atomic_write(out / "leaderboard.csv", _csv(leaderboard_frame(board)))
    _atomic_write(out / "choices.csv", _csv(choices_frame(experiments)))
    _atomic_write(out / "runs.csv", _csv(runs if runs is not None else pd.DataFrame()))
    if features is not None:
        _atomic_write(out / "features.csv", _csv(features))

    logs = ompl_logs(experiments, suite_name=suite.name, setup=_setup_lines(suite), seed=report.seed,
                     time_limit_s=suite.execution.timeout_s, created=board["created"],
                     cost_histories=report_data.cost_histories if report_data else None)
    _atomic_write(out / "ompl.log", "".join(logs.values()))
    if len(logs) > 1:
        (out / "ompl").mkdir(exist_ok=True)
        for name, text in logs.items():
            _atomic_write(out / "ompl" / f"{name}.log", text)

    images: dict[str, bytes] = {}
    if draw_figures:
        advance(0, "figures")
        if shared is None:
            images.update(render_figures(experiments, board, runs, polar))
        else:
            drawn = shared.collect(lambda name: render_figure(name, experiments, board, runs, polar))
            images.update((name, drawn[name]) for name in order if name in drawn)  # render_figures' own order
    if extra_images:
        advance(0, "pictures")
    for name, png in (extra_images or {}).items():  # pictures still being drawn are waited for here
        images[name if name.endswith(".png") else f"{name}.png"] = png
    if isinstance(extra_images, PendingImages) and len(extra_images) and "stages_s" in board["dataset"]:
        # drawn in the render process while the lines above ran: their time is known only now
        board["dataset"]["stages_s"]["renders"] = round(extra_images.wall_s, 2)
        _atomic_write(out / "leaderboard.json", json.dumps(board, indent=2) + "\n", counted=False)  # again
    if images:
        (out / "figures").mkdir(exist_ok=True)
        for name, png in images.items():
            _atomic_write(out / "figures" / Path(name).name, png)

    try:
        suite_yaml = Path(suite_path).read_text("utf-8")
    except OSError as exc:
        suite_yaml = f"# could not read {suite_path}: {exc}"
    _atomic_write(out / "report.html", render_html(board, experiments, suite_yaml, suite.description, images,
                                                   explore=report_data.explore if report_data else None))

    if report_data is not None and report_data.situations is not None:  # for harness export robometrics
        _atomic_write(out / "situations.json", json.dumps(report_data.situations) + "\n")
    return board
