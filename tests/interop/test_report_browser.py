"""The smoke run's report.html in a real headless Chromium (issue 18 item 4): it loads without a
console error, its tables sort, the situation browser switches situations and the 3-D view draws
and animates. Chromium comes from the system's packages (``apt-get install chromium``), driven by
Playwright with ``executable_path`` (Playwright's own browser download is not used); the test
skips with the reason when either is missing."""

from __future__ import annotations

import io
import shutil

import numpy as np
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.extra]  # the shared smoke run; playwright from the interop extra

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)


@pytest.fixture(scope="module")
def page(smoke_run):
    if CHROMIUM is None:
        pytest.skip("no Chromium on this machine (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install -e '.[interop]')")
    out, _ = smoke_run
    errors: list[str] = []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        pg = browser.new_page(viewport={"width": 1300, "height": 1000})
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto((out / "report.html").resolve().as_uri())
        pg.wait_for_function("window.harnessExplorer !== undefined", timeout=20_000)
        yield pg, errors
        browser.close()


def _column(pg, table: str, col: int) -> list[str]:
    """Column ``col`` of the first table matching ``table``, top to bottom as shown."""
    return pg.evaluate("([s, c]) => Array.from(document.querySelector(s).tBodies[0].rows)"
                       ".map(r => r.cells[c].textContent.trim())", [table, col])


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)


def test_page_loads_without_console_errors(page):
    pg, errors = page
    assert pg.title().startswith("smoke")
    assert errors == []


def test_leaderboard_sorts_by_a_clicked_column(page):
    pg, errors = page
    header = pg.locator("table.sortable").first.locator("th", has_text="best goal")
    header.click()
    values = [float(v) for v in _column(pg, "table.sortable", 6)]
    assert values == sorted(values) and len(values) == 18
    header.click()
    values = [float(v) for v in _column(pg, "table.sortable", 6)]
    assert values == sorted(values, reverse=True)
    pg.locator("table.sortable").first.locator("th", has_text="method").click()
    names = _column(pg, "table.sortable", 1)
    assert names == sorted(names)
    assert errors == []


def test_situation_browser_shows_goals_by_cost_and_every_choice(page):
    pg, errors = page
    options = pg.eval_on_selector("#explore-situation", "s => Array.from(s.options).map(o => o.text)")
    assert len(options) == 4 and all(o.startswith("test/") for o in options)  # smoke: 4 test situations
    seen = set()
    for i in range(len(options)):
        pg.select_option("#explore-situation", str(i))
        costs = [float(c) for c in _column(pg, "#explore-goals", 3) if c != "–"]
        assert costs and costs == sorted(costs)
        assert len(_column(pg, "#explore-choices", 0)) == 18
        seen.add(tuple(costs))
    assert len(seen) == 4  # each situation shows its own goals
    rendered = [i for i, o in enumerate(options) if "rendered" in o]
    assert len(rendered) == 1  # the report renders one test situation per experiment
    pg.select_option("#explore-situation", str(rendered[0]))
    assert pg.eval_on_selector("#explore-render img", "i => i.naturalWidth") > 0
    assert errors == []


def test_three_d_view_draws_and_animates(page):
    pg, errors = page
    pg.select_option("#explore-situation", "0")
    # a learner's choice: a goal with a stored trajectory
    index = pg.eval_on_selector("#explore-method", "s => Array.from(s.options).findIndex(o => /goal \\d/.test(o.text))")
    assert index >= 0
    pg.select_option("#explore-method", str(index))
    canvas = pg.locator("#explore-canvas")
    first = _pixels(canvas.screenshot())
    pg.wait_for_timeout(700)
    second = _pixels(canvas.screenshot())
    assert first.std() > 20  # not blank: background, table, mount, robot
    robot_orange = ((first[..., 0] > 180) & (first[..., 1] > 90) & (first[..., 1] < 200) & (first[..., 2] < 120)).mean()
    assert robot_orange > 0.005  # the robot's spheres are drawn
    assert np.abs(first - second).mean() > 0.05  # it moves along the trajectory
    assert errors == []
