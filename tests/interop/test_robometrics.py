"""`harness export robometrics` / `harness import robometrics` (issue 18 item 2): a round trip keeps
situations and goal sets identical, and an exported file has exactly the format's documented keys."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from harness.errors import BadInputError
from harness.interop.robometrics import PROBLEM_KEYS, situations_from_problems
from tests.helpers import run_harness

pytestmark = pytest.mark.slow  # uses the shared smoke run


@pytest.fixture(scope="module")
def exported(smoke_run, tmp_path_factory):
    out, _ = smoke_run
    path = tmp_path_factory.mktemp("robometrics") / "smoke.yaml"
    result = run_harness("export", "robometrics", out, "--out", path)
    assert result.returncode == 0, result.stderr
    return path


def _situations(path):
    return json.loads(path.read_text())


def test_round_trip_keeps_situations_and_goal_sets_identical(smoke_run, exported, tmp_path):
    out, _ = smoke_run
    original = _situations(out / "situations.json")
    back = tmp_path / "back.json"
    result = run_harness("import", "robometrics", exported, "--yaw-samples", original["yaw_samples"],
                         "--out", back)
    assert result.returncode == 0, result.stderr
    imported = _situations(back)
    assert imported["splits"] == original["splits"]  # geometry, start, yaw indices, yaws and IK, bit for bit
    assert (imported["robot"], imported["grasp_height"]) == (original["robot"], original["grasp_height"])
    assert sum(len(v) for v in original["splits"].values()) == 13  # smoke: 6 + 3 + 4 situations


def test_without_goal_ik_our_ik_rebuilds_the_same_goal_sets(smoke_run, exported, tmp_path):
    from harness.world.robot import load_robot

    out, _ = smoke_run
    original = _situations(out / "situations.json")
    doc = yaml.safe_load(exported.read_text())
    test_only = {"test": doc["test"]}
    for problem in test_only["test"]:
        del problem["goal_ik"]
    splits, height, notes = situations_from_problems(test_only, load_robot("panda"),
                                                     yaw_samples=original["yaw_samples"])
    assert height == original["grasp_height"] and notes == []
    want = original["splits"]["test"]
    assert len(splits["test"]) == len(want)
    for fixed, item in zip(splits["test"], want):
        assert fixed.situation.to_dict() == item["situation"]
        assert [k for k, _, _ in fixed.goals] == [g["yaw_index"] for g in item["goals"]]
        for (_, yaw, q), g in zip(fixed.goals, item["goals"]):
            assert yaw == g["yaw"]
            np.testing.assert_allclose(q, g["q"], atol=1e-9)  # the same seeded IK


def test_exported_file_has_the_formats_documented_keys(exported):
    """robometrics' ``structure_problems`` asserts exactly these keys; cuRobo reads the same."""
    doc = yaml.safe_load(exported.read_text())
    assert list(doc) == ["train", "validation", "test"]
    for name, problems in doc.items():
        assert problems, name
        for p in problems:
            assert set(p) == set(PROBLEM_KEYS)
            assert set(p["obstacles"]) == {"cuboid", "cylinder"}
            assert "table" in p["obstacles"]["cuboid"] and "target" in p["obstacles"]["cylinder"]
            for cub in p["obstacles"]["cuboid"].values():
                assert set(cub) == {"dims", "pose"} and len(cub["dims"]) == 3 and len(cub["pose"]) == 7
                assert np.isclose(np.linalg.norm(cub["pose"][3:]), 1.0)
            for cyl in p["obstacles"]["cylinder"].values():
                assert set(cyl) == {"radius", "height", "pose"} and len(cyl["pose"]) == 7
            assert set(p["goal_pose"]) == {"frame", "position_xyz", "quaternion_wxyz"}
            assert np.isclose(np.linalg.norm(p["goal_pose"]["quaternion_wxyz"]), 1.0)
            assert len(p["start"]) == 7 and p["goal_ik"] and all(len(q) == 7 for q in p["goal_ik"])
            assert p["world_frame"] == "panda_link0" and p["collision_buffer_ik"] >= 0.0
            # the goal pose is the grasp point on the target's axis at the first goal
            target = p["obstacles"]["cylinder"]["target"]["pose"]
            assert np.allclose(p["goal_pose"]["position_xyz"][:2], target[:2], atol=1e-4)


def test_a_problem_without_the_target_is_refused_with_its_place(exported):
    from harness.world.robot import load_robot

    doc = yaml.safe_load(exported.read_text())
    del doc["test"][2]["obstacles"]["cylinder"]["target"]
    with pytest.raises(BadInputError, match=r"test\[2\]: no cylinder named 'target'"):
        situations_from_problems({"test": doc["test"]}, load_robot("panda"), source="f.yaml")
    doc["test"][0]["extra"] = 1
    with pytest.raises(BadInputError, match=r"test\[0\]: unknown key\(s\) extra"):
        situations_from_problems({"test": doc["test"][:1]}, load_robot("panda"))


def test_invalid_problems_are_skipped_as_curobo_does(exported):
    from harness.world.robot import load_robot

    doc = yaml.safe_load(exported.read_text())
    doc["test"][1]["collision_buffer_ik"] = -1.0
    splits, _, notes = situations_from_problems({"test": doc["test"]}, load_robot("panda"), yaw_samples=12)
    assert len(splits["test"]) == len(doc["test"]) - 1 and "test[1]" in notes[0]
