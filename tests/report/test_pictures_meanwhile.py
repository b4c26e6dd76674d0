"""The report's pictures show replication 0, so they are submitted to the render process as soon as
it is complete and drawn while the later replications run (docs/design.md §3), instead of holding
up the end of the run with one core idle."""

from __future__ import annotations

import harness.pipeline
import harness.report.pictures
from harness.pipeline import run_suite
from tests.helpers import tiny_panda_suite, write_suite

SUITE = tiny_panda_suite("pictures-meanwhile", replications=2,
                        report="{figures: true, render: true, bootstrap: 50}")


def test_the_pictures_of_replication_0_are_submitted_before_replication_1_starts(monkeypatch, tmp_path):
    events: list[str] = []
    real_replicate = harness.pipeline._replicate

    def replicate(rep_suite, r, *args, **kwargs):
        events.append(f"replication {r} starts")
        return real_replicate(rep_suite, r, *args, **kwargs)

    def report_images(*args, **kwargs):
        events.append("pictures")
        return {}

    monkeypatch.setattr(harness.pipeline, "_replicate", replicate)
    monkeypatch.setattr(harness.report.pictures, "report_images", report_images)
    result = run_suite(write_suite(tmp_path, SUITE), tmp_path / "out", tmp_path / "cache", executor="serial")
    assert result.exit_code == 0
    assert events == ["replication 0 starts", "pictures", "replication 1 starts"], events
