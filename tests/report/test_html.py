"""report.html as a page to explore (issue 18 item 4), checked without a browser: still one file with
no external resource, sortable leaderboard tables whose numeric cells carry their sort keys, and the
situation browser's data embedded as JSON the page can parse (the browser test is in
tests/interop/test_report_browser.py)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from harness.report import write_outputs
from harness.report.explore import ReportData, robot_json
from tests.helpers import make_suite, runs_table


@pytest.fixture(scope="module")
def robot():
    from harness.world.robot import load_robot

    return load_robot("panda")


def _explore(robot, experiment):
    box = {"type": "box", "size": [0.8, 1.2, 0.2], "position": [0.75, 0.0, 0.1], "orientation": [0, 0, 0, 1]}
    bottle = {"type": "cylinder", "radius": 0.03, "height": 0.2, "position": [0.6, 0.0, 0.3],
              "orientation": [0, 0, 0, 1]}
    trajectory = np.linspace(robot.nominal, robot.nominal + 0.3, 5).round(4).tolist()
    return {"robot": robot_json(robot), "trajectories": {"k1": trajectory},
            "experiments": [{"name": experiment.name, "situations": [{
                "id": "test/0", "start": robot.nominal.tolist(),
                "scene": {"table": box, "target": bottle, "obstacles": [dict(box, size=[0.05, 0.05, 0.2])]},
                "goals": [{"yaw_index": 3, "yaw": 1.1, "cost": 1.0, "status": "converged"}],
                "choices": [{"method": "ioc (vanilla)", "yaw_index": 3, "loss": 0.0, "cost": 1.0,
                             "status": "converged</script><b>", "collision_free": True, "excluded": False,
                             "run": "k1"}],
                "render": None}]}]}


@pytest.fixture
def page(tmp_path, tables, main_experiment, dataset, robot):
    suite, path = make_suite(tmp_path)
    explore = _explore(robot, main_experiment)
    write_outputs(tmp_path / "run", suite, path, [main_experiment], runs_table(*tables.values()), None, dataset,
                  figures=False, report_data=ReportData(explore=explore))
    return (tmp_path / "run" / "report.html").read_text(), explore


def test_one_file_without_external_resources(page):
    html, _ = page
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html)
    assert "<link" not in html and not re.search(r"<script[^>]+src=", html)
    assert html.count("<script>") == 1 and "makeSortable" in html and "class View3D" in html


def test_leaderboard_tables_are_sortable_with_numeric_keys(page, main_experiment):
    html, _ = page
    table = html[html.index("<table class='sortable'>"):]
    table = table[:table.index("</table>")]
    assert "<thead>" in table and "<tbody>" in table
    means = [float(v) for v in re.findall(r"<tr[^>]*><td>[^<]*</td><td class='l'>[^<]*</td><td class='l'>[^<]*</td>"
                                          r"<td data-v='([^']+)'>", table)]
    scored = [m for m in main_experiment.methods if m.error is None]
    assert len(means) == len(scored) and means == sorted(means)  # rows start sorted by the mean


def test_situation_browser_data_is_embedded_and_parses(page):
    html, explore = page
    m = re.search(r"<script type='application/json' id='explore-data'>(.*?)</script>", html, re.S)
    assert m is not None
    assert "</script><b>" not in m.group(1)  # a value cannot end the element early
    assert json.loads(m.group(1)) == explore
    for element in ("explore-canvas", "explore-goals", "explore-choices", "explore-situation"):
        assert f"id='{element}'" in html


def test_without_explore_data_there_is_no_browser(tmp_path, tables, main_experiment, dataset):
    suite, path = make_suite(tmp_path)
    write_outputs(tmp_path / "run", suite, path, [main_experiment], runs_table(*tables.values()), None, dataset,
                  figures=False)
    html = (tmp_path / "run" / "report.html").read_text()
    assert "explore-data" not in html.split("<script>")[0] and "<table class='sortable'>" in html
