"""The run directory of docs/design.md §6: leaderboard.json against its JSON Schema, tables, figures only
when their data exists, a self-contained report.html (issue 8 items 1-2)."""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import jsonschema
import pandas as pd
import pytest

import harness
from harness.report import write_outputs
from harness.report.leaderboard import validate_leaderboard

from tests.helpers import make_suite, runs_table

SCHEMA = Path(harness.__file__).parent / "schemas" / "leaderboard.schema.json"
DATASET = {"situations": {"train": 12, "validation": 6, "test": 8}, "optimizer_runs": 208, "cached_runs": 8,
           "wall_s": 3.5}
ALL_FIGURES = {"fig9_left.png", "fig9_right.png", "fig8_similarity.png", "fig4_polar.png", "fig6_truncation.png"}


@pytest.fixture(scope="module")
def written(tmp_path_factory, tables, main_experiment):
    tmp = tmp_path_factory.mktemp("written")
    suite, suite_path = make_suite(tmp)
    runs = runs_table(tables["train"], tables["validation"], tables["test"])
    out = tmp / "run"
    board = write_outputs(out, suite, suite_path, [main_experiment], runs, None, DATASET)
    return out, board, main_experiment


def test_every_output_file_is_written(written):
    out, board, _ = written
    for name in ("leaderboard.json", "leaderboard.md", "leaderboard.csv", "choices.csv", "runs.csv",
                 "report.html", "ompl.log"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert json.loads((out / "leaderboard.json").read_text()) == board


def test_written_leaderboard_validates_against_the_schema_file(written):
    out, board, _ = written
    schema = json.loads(SCHEMA.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(json.loads((out / "leaderboard.json").read_text()), schema)
    assert board["schema"] == 1 and board["suite"] == "synthetic"
    assert board["harness_version"] == harness.__version__ and board["git"]
    assert board["created"].endswith("Z")
    assert board["dataset"] == {"situations": {"train": 12, "validation": 6, "test": 8},
                                "optimizer_runs": 208, "cached_runs": 8, "wall_s": 3.5}


def test_leaderboard_rows_follow_design_section_6(written):
    _, board, result = written
    (exp,) = board["experiments"]
    assert exp["name"] == "main"
    rows = exp["rows"]
    assert {(r["method"], r["variant"]) for r in rows} == {(m.method, m.variant) for m in result.methods}
    means = [r["loss_over_min_pct"]["mean"] for r in rows]
    assert means == sorted(means)  # sorted by mean loss
    by = {(r["method"], r["variant"]): r for r in rows}
    oracle = by[("oracle", None)]
    assert oracle["loss_over_min_pct"]["mean"] == 0.0 and oracle["best_goal_rate"] == 1.0
    for r in rows:
        assert set(r) >= {"method", "variant", "loss_over_min_pct", "best_goal_rate", "collision_free_rate",
                          "n_test_situations", "hyperparameters", "fit_s", "choose_ms"}
        lo, hi = r["loss_over_min_pct"]["ci95"]
        assert lo <= r["loss_over_min_pct"]["mean"] <= hi
        assert r["n_test_situations"] == 7 and r["excluded_situations"] == 1  # test/5: every goal failed
    de = by[("linear_regression", "data_efficient")]
    assert set(de["hyperparameters"]) == {"truncate"}
    for variant in ("vanilla", "data_efficient"):  # test/0's predicted goal failed: counted, not dropped
        assert by[("linear_regression", variant)]["failed_choices"] == 1


def test_tables_for_people_and_spreadsheets(written):
    out, board, result = written
    csv = pd.read_csv(out / "leaderboard.csv")
    assert len(csv) == len(board["experiments"][0]["rows"])
    assert list(csv["loss_mean_pct"]) == [r["loss_over_min_pct"]["mean"] for r in board["experiments"][0]["rows"]]
    choices = pd.read_csv(out / "choices.csv")
    assert len(choices) == len(result.methods) * 8  # one row per (method, test situation), excluded kept
    assert choices["excluded"].sum() == len(result.methods)
    md = (out / "leaderboard.md").read_text()
    assert "## main" in md and "| linear_regression | data_efficient |" in md


def test_figures_exist_when_their_data_exists(written):
    out, _, _ = written
    made = {p.name for p in (out / "figures").iterdir()}
    # main suite: no experiment sets `similarity`, so Fig. 8 has no data and is left out
    # issue 15: the paired win-rate matrix and the validation searches, one of each per experiment
    assert made == ALL_FIGURES - {"fig8_similarity.png"} | {"paired_main.png", "validation_main.png"}
    for p in (out / "figures").iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (out / "report.html").read_text()
    assert "figures/paired_main.png" in html and "Paired win rates (main)" in html
    assert "figures/validation_main.png" in html and "Validation search (main)" in html
    assert "<th>group</th>" in html  # the rank groups are in the report's tables too


def test_leaderboard_carries_the_issue_15_fields(written):
    out, board, result = written
    exp = board["experiments"][0]
    assert exp["excluded_no_collision_free"] == 1  # the synthetic test split has one situation whose runs all fail
    scored = [r for r in exp["rows"] if r.get("error") is None]
    bounds = [r for r in scored if r["sees_test_outcomes"]]
    ranked = [r for r in scored if not r["sees_test_outcomes"]]
    # the oracle sees the test outcomes: a bound, never ranked nor the paired reference
    assert [r["method"] for r in bounds] == ["oracle"]
    assert bounds[0]["rank_group"] is None and "paired_vs_best" not in bounds[0]
    assert all(isinstance(r["rank_group"], int) and r["rank_group"] >= 1 for r in ranked)
    assert ranked[0]["rank_group"] == 1 and "paired_vs_best" not in ranked[0]
    assert all(r["paired_vs_best"]["reference"] == ranked[0]["method"] + (f" ({ranked[0]['variant']})"
               if ranked[0]["variant"] else "") for r in ranked[1:])
    # p-values keep their significant digits in the JSON (no p printed as 0 by decimal rounding)
    assert all(r["paired_vs_best"]["p"] is None or r["paired_vs_best"]["p"] > 0 for r in ranked[1:])
    assert all(len(r["per_situation"]) == r["n_test_situations"] for r in scored)
    assert {c["method"] for c in exp["variant_comparisons"]} >= {"linear_regression"}
    csv = pd.read_csv(out / "leaderboard.csv")
    assert [None if pd.isna(v) else v for v in csv["rank_group"]] == [r.get("rank_group") for r in exp["rows"]]
    md = (out / "leaderboard.md").read_text()
    assert "Data-efficient vs vanilla" in md and "linear_regression: data-efficient − vanilla" in md


def test_figures_are_left_out_without_their_data(tmp_path, tables, similarity_experiments, dataset):
    text = (
        "name: far\nsplits:\n  train: {count: 6, seed: 1}\n  test: {count: 8, seed: 3}\n"
        "experiments:\n"
        + "".join(f"  - {{name: far_{i}, train: train, test: test, similarity: {s}}}\n"
                  for i, s in enumerate((0.0, 0.5, 1.0)))
        + "methods:\n  - {learner: linear_regression, variants: [vanilla, data_efficient]}\n"
          "  - {learner: random}\n"
    )
    suite, path = make_suite(tmp_path, text)
    out = tmp_path / "far"
    # no runs table and no goal counts: no Fig. 4, no Fig. 9 right; no non-similarity experiment: no Fig. 9 left
    write_outputs(out, suite, path, similarity_experiments, pd.DataFrame(), None, dataset)
    made = {p.name for p in (out / "figures").iterdir()}
    assert "fig8_similarity.png" in made
    assert not made & {"fig9_left.png", "fig9_right.png", "fig4_polar.png"}
    board = json.loads((out / "leaderboard.json").read_text())
    assert [e["similarity"] for e in board["experiments"]] == [0.0, 0.5, 1.0]
    # figures off: no figures directory at all, every other file still written
    off = tmp_path / "off"
    write_outputs(off, suite, path, similarity_experiments, pd.DataFrame(), None, dataset, figures=False)
    assert not (off / "figures").exists() and (off / "report.html").is_file()
    assert sorted(p.name for p in (off / "ompl").iterdir()) == ["far_0.log", "far_1.log", "far_2.log"]


def test_extra_images_are_written_and_embedded(tmp_path, main_experiment, dataset):
    suite, path = make_suite(tmp_path)
    png = (b"\x89PNG\r\n\x1a\n" + b"\x00" * 16)
    out = tmp_path / "x"
    write_outputs(out, suite, path, [main_experiment], pd.DataFrame(), pd.DataFrame({"a": [1]}), {
        "situations": {}, "optimizer_runs": 0, "cached_runs": 0, "wall_s": 0.0}, figures=False,
        extra_images={"scene_test_0": png})
    assert (out / "figures" / "scene_test_0.png").read_bytes() == png
    assert (out / "features.csv").is_file()
    assert "scene_test_0.png" in (out / "report.html").read_text()


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.tags, self.imgs = [], [], 0

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.imgs += tag == "img"
        for name, value in attrs:
            if name in ("src", "href", "srcset", "data", "poster", "action"):
                self.refs.append((tag, name, value or ""))


def test_report_html_is_self_contained(written):
    out, board, _ = written
    text = (out / "report.html").read_text()
    parser = _Refs()
    parser.feed(text)
    external = [r for r in parser.refs if not (r[2].startswith("data:") or r[2].startswith("#"))]
    assert external == []
    # an inline <script> (the issue-18 report browser) is self-contained; one with src= is caught above
    assert "link" not in parser.tags and "iframe" not in parser.tags
    assert "url(" not in text  # no CSS-loaded resources either
    assert parser.imgs == len(list((out / "figures").iterdir()))
    assert "name: synthetic" in text  # the suite that produced it
    assert harness.__version__ in text and "numpy" in text  # and the versions
    assert "validation search: linear_regression (data_efficient)" in text


def test_validate_leaderboard_rejects_non_leaderboards(written):
    _, board, _ = written
    for bad in ({}, {"schema": 2}, [], {**board, "schema": 2},
                {**board, "experiments": [{"name": "x", "rows": [{"method": "m"}]}]}):
        with pytest.raises(jsonschema.ValidationError):
            validate_leaderboard(bad)
    validate_leaderboard(board)
