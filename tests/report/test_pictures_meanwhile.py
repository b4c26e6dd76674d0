"""The report's pictures show replication 0, so they are submitted to the render process as soon as
it is complete and drawn while the later replications run (docs/design.md §3), instead of holding
up the end of the run with one core idle."""

from __future__ import annotations

import harness.pipeline
import harness.report.pictures
from harness.pipeline import run_suite
from tests.helpers import write_suite

SUITE = """\
name: pictures-meanwhile
robot: panda
replications: 2
task:
  goal_set: {yaw_samples: 8}
optimizer:
  plugin: goalset_chomp
  params: {n_waypoints: 16, max_iterations: 20}
splits:
  train: {count: 2, seed: 101}
  test: {count: 2, seed: 303}
experiments:
  - {name: main, train: train, test: test}
methods:
  - {learner: linear_regression}
  - {learner: oracle}
report: {figures: true, render: true, bootstrap: 50}
"""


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
