"""Rendering: offscreen pictures of real situations on the real Panda (issue 11).

Every picture is checked on its pixels and pybullet's segmentation mask, so a renderer that draws
nothing, draws the wrong bodies or ignores the configurations fails. The run tables here are small
and hand-made (costs chosen, trajectories straight lines through real IK goals, committed to a real
Store): rendering must not depend on how well the optimizer does today.
"""

from __future__ import annotations

import io
import json
import textwrap

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from PIL import Image

from harness.api import Choice
from harness.evaluation import ExperimentResult, MethodResult, score_choice
from harness.pipeline import World
from harness.plugins import get_plugin_manager
from harness.report.pictures import (
    best_method,
    choice_picture,
    goals_picture,
    report_images,
    representative_choice,
    situation_goals,
)
from harness.report.render import (
    BEST_RGBA,
    CHOSEN_RGBA,
    MIN_HEIGHT,
    MIN_WIDTH,
    UNCOLOURED_RGBA,
    WORST_RGBA,
    body_ids,
    cost_colours,
    ghost_waypoints,
    render_scene,
)
from harness.report.render_cli import select_choice
from harness.report.write import choices_frame
from harness.store import RUN_COLUMNS, Store
from harness.suite import load_suite
from harness.world.robot import load_robot
from harness.world.situations import sample_situations
from harness.worlds import goal_set_for

W, H = 200, 150  # small pictures keep the tests fast; the size test renders the default size

SUITE = textwrap.dedent("""\
    name: render-test
    robot: panda
    task: {goal_set: {yaw_samples: 8, ik_restarts: 4}}
    optimizer: {plugin: goalset_chomp, params: {n_waypoints: 32, max_iterations: 60}}
    splits:
      test: {count: 2, seed: 7, clutter: {count: [1, 2]}}
    experiments: [{name: main, train: test, test: test}]
    methods: [{learner: ioc}, {learner: oracle}]
    report: {polar_situation: 0}
""")


# ---------------------------------------------------------------------------------------------
# Fixtures: a suite, its situations and goal sets, a hand-made run directory and store
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def robot():
    return load_robot("panda")


@pytest.fixture(scope="module")
def suite_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("suite") / "render-test.yaml"
    path.write_text(SUITE)
    return path


@pytest.fixture(scope="module")
def suite(suite_path):
    return load_suite(suite_path, plugins=get_plugin_manager())


@pytest.fixture(scope="module")
def worlds(suite, robot):
    out = []
    for s in sample_situations("test", suite.splits["test"], robot):
        gs = goal_set_for(s, robot, suite.task.goal_set)
        out.append(World(s, s.scene(), gs))
    assert all(len(w.goal_set.goals) >= 2 for w in out), "the fixture needs two goals per situation"
    return out


def _row(situation, goal, cost, status="converged", init="straight_line", key=None):
    row = {c: "" for c in RUN_COLUMNS}
    row.update(
        run_key=key or f"{situation.situation_id}#{goal.yaw_index}#{init}",
        situation_id=situation.situation_id,
        situation_key=situation.key(), split=situation.split, yaw_index=goal.yaw_index, yaw=goal.yaw,
        final_yaw=goal.yaw, goal_q=json.dumps([float(x) for x in goal.q]), cost=cost, cost_prior=cost,
        cost_obstacle=0.0, status=status, iterations=10, wall_s=0.01, collision_free=status == "converged",
        optimizer="goalset_chomp", optimizer_version="1", init=init, error="",
    )
    return row


@pytest.fixture(scope="module")
def experience(worlds, tmp_path_factory):
    """runs.csv rows for every goal (cost rising with the yaw index; the last goal's run failed),
    straight-line trajectories in a real Store, and a choices.csv in which ioc picked a goal that
    is not the best one."""
    cache = tmp_path_factory.mktemp("cache")
    run_dir = tmp_path_factory.mktemp("run")
    rows = []
    with Store.open(cache) as store:
        for w in worlds:
            goals = w.goal_set.goals
            for i, g in enumerate(goals):
                failed = i == len(goals) - 1 and len(goals) > 2
                status = "diverged" if failed else "converged"
                row = _row(w.situation, g, np.nan if failed else 1.0 + 0.5 * i, status)
                line = np.linspace(np.asarray(w.situation.start), g.q, 16)
                rows.append(store.commit(row, None if failed else line))
    runs = pd.DataFrame(rows, columns=list(RUN_COLUMNS))
    runs.to_csv(run_dir / "runs.csv", index=False)
    w0 = worlds[0]
    frame = runs[runs["situation_id"] == w0.situation.situation_id].reset_index(drop=True)
    # ioc chose goals[1], not the best one; the oracle chose the best, goals[0]
    choice = score_choice(w0.situation.situation_id, frame, Choice(row=1), None)
    choice["choose_ms"] = 0.1
    ioc = MethodResult("ioc", "data_efficient", {}, [], pd.DataFrame([choice]), 0.0)
    best = score_choice(w0.situation.situation_id, frame, Choice(row=0), None)
    best["choose_ms"] = 0.1
    oracle = MethodResult("oracle", None, {}, [], pd.DataFrame([best]), 0.0)
    experiment = ExperimentResult("main", None, [ioc, oracle])
    choices_frame([experiment]).to_csv(run_dir / "choices.csv", index=False)
    return {"runs": runs, "cache": cache, "run_dir": run_dir, "experiment": experiment}


def _ids(situation, n_configurations, n_ghosts=0):
    return body_ids(situation, n_configurations, n_ghosts)


# ---------------------------------------------------------------------------------------------
# render_scene
# ---------------------------------------------------------------------------------------------
def test_picture_is_not_blank_and_shows_scene_and_robot(worlds, robot):
    s = worlds[0].situation
    rgb, seg = render_scene(s, robot, [(np.asarray(s.start), None)], width=W, height=H)
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
    assert seg.shape == (H, W)
    assert rgb.astype(float).var() > 200.0  # a blank or flat image has (almost) no variance
    ids = _ids(s, 1)
    visible = set(np.unique(seg).tolist())
    assert ids.robots[0] in visible  # the robot's pixels are there
    assert (seg == ids.robots[0]).sum() > 0.01 * W * H
    assert {ids.primitives["table"], ids.primitives["target"]} <= visible
    # nothing but the bodies the layout names (and the background)
    known = set(ids.primitives.values()) | {ids.floor, *ids.robots, -1}
    assert visible <= known


def test_two_situations_give_different_pictures(worlds, robot):
    a, b = (w.situation for w in worlds[:2])
    assert a.key() != b.key()
    rgb_a, seg_a = render_scene(a, robot, [(np.asarray(a.start), None)], width=W, height=H)
    rgb_b, seg_b = render_scene(b, robot, [(np.asarray(b.start), None)], width=W, height=H)
    assert np.abs(rgb_a.astype(int) - rgb_b.astype(int)).mean() > 1.0
    target = _ids(a, 1).primitives["target"]
    assert not np.array_equal(seg_a == target, seg_b == target)  # the bottle moved


def test_chosen_goal_picture_differs_from_start(worlds, robot):
    w = worlds[0]
    s, goal = w.situation, w.goal_set.goals[0]
    start_rgb, start_seg = render_scene(s, robot, [(np.asarray(s.start), None)], width=W, height=H)
    goal_rgb, goal_seg = render_scene(s, robot, [(goal.q, CHOSEN_RGBA)], width=W, height=H)
    robot_id = _ids(s, 1).robots[0]
    moved = (start_seg == robot_id) ^ (goal_seg == robot_id)
    assert moved.sum() > 0.01 * W * H  # the arm covers other pixels
    assert np.abs(start_rgb.astype(int) - goal_rgb.astype(int)).mean() > 1.0


def test_default_picture_size_and_the_camera_frames_the_table(worlds, robot):
    s = worlds[0].situation
    rgb, seg = render_scene(s, robot, [(np.asarray(s.start), None)])
    assert rgb.shape[0] >= MIN_HEIGHT and rgb.shape[1] >= MIN_WIDTH
    assert rgb.shape == (720, 960, 3)
    table = seg == _ids(s, 1).primitives["table"]
    assert table.sum() > 0.05 * table.size
    # the whole table is inside the picture: none of its pixels touch the border
    assert not (table[0].any() or table[-1].any() or table[:, 0].any() or table[:, -1].any())
    robot_px = seg == _ids(s, 1).robots[0]
    assert not (robot_px[0].any() or robot_px[:, 0].any() or robot_px[:, -1].any())


def test_tint_colours_the_robot(worlds, robot):
    s = worlds[0].situation
    q = np.asarray(s.start)
    rid = _ids(s, 1).robots[0]
    natural, seg_n = render_scene(s, robot, [(q, None)], width=W, height=H)
    green, seg_g = render_scene(s, robot, [(q, BEST_RGBA)], width=W, height=H)
    assert np.array_equal(seg_n, seg_g)  # same geometry
    g = green[seg_g == rid].astype(float).mean(axis=0)
    n = natural[seg_n == rid].astype(float).mean(axis=0)
    assert g[1] > g[0] + 20 and g[1] > g[2] + 20  # green dominates
    assert abs(n[1] - n[0]) < 20  # the Panda's own colours are grey and white


def test_later_configurations_cover_coincident_earlier_ones(worlds, robot):
    s = worlds[0].situation
    q = np.asarray(s.start)
    _, seg = render_scene(s, robot, [(q, None), (q, CHOSEN_RGBA)], width=W, height=H)
    first, second = _ids(s, 2).robots
    # the same configuration twice: the later one is drawn, no z-fighting speckles of the first
    assert (seg == second).sum() > 20 * max(1, (seg == first).sum())


def test_ghosts_are_translucent_and_composited(worlds, robot):
    w = worlds[0]
    s, goal = w.situation, w.goal_set.goals[0]
    start = np.asarray(s.start)
    traj = np.linspace(start, goal.q, 16)
    configs = [(start, None), (goal.q, CHOSEN_RGBA)]
    with_ghosts, seg = render_scene(s, robot, configs, traj, width=W, height=H, n_ghosts=3)
    without, seg0 = render_scene(s, robot, configs, width=W, height=H)
    ids = _ids(s, 2, 3)
    ghost = np.isin(seg, ids.ghosts)
    assert ghost.sum() > 0.005 * W * H
    # outside the ghosts the picture is exactly the ghost-free one; under them it is blended
    assert np.array_equal(with_ghosts[~ghost], without[~ghost])
    assert np.array_equal(seg[~ghost], seg0[~ghost])
    changed = np.any(with_ghosts[ghost] != without[ghost], axis=1)
    assert changed.mean() > 0.5
    # translucent: what is behind a ghost still shows (the picture differs from the opaque ghost colour)
    assert with_ghosts[ghost].astype(float).std(axis=0).max() > 5.0


def test_bad_configuration_is_refused(worlds, robot):
    s = worlds[0].situation
    with pytest.raises(ValueError, match="7 values"):
        render_scene(s, robot, [(np.zeros(3), None)], width=W, height=H)


def test_ghost_waypoints_and_cost_colours():
    traj = np.arange(20.0)[:, None] * np.ones((1, 7))
    picks = ghost_waypoints(traj, 4)
    assert len(picks) == 4 and picks[-1, 0] == 19.0 and picks[0, 0] > 0.0
    assert len(ghost_waypoints(traj[:1], 4)) == 0 and len(ghost_waypoints(None)) == 0
    colours = cost_colours([3.0, 1.0, np.nan, 2.0])
    assert colours[1] == pytest.approx(BEST_RGBA) and colours[0] == pytest.approx(WORST_RGBA)
    assert colours[2] == UNCOLOURED_RGBA
    assert cost_colours([np.nan]) == [UNCOLOURED_RGBA]


# ---------------------------------------------------------------------------------------------
# Pictures: goals by cost, a method's choice
# ---------------------------------------------------------------------------------------------
def test_situation_goals_reads_costs_from_the_run_table(worlds, experience):
    w = worlds[0]
    runs = experience["runs"]
    goals, note = situation_goals(w.situation, runs, w.goal_set)
    assert note == ""
    assert list(goals["yaw_index"]) == [g.yaw_index for g in w.goal_set.goals]
    np.testing.assert_allclose(np.stack(goals["q"]), np.stack([g.q for g in w.goal_set.goals]))
    assert goals["cost"].iloc[0] == pytest.approx(1.0)
    if len(goals) > 2:
        assert np.isnan(goals["cost"].iloc[-1])  # the failed run has no cost
    # a nearest-neighbour re-run (from a trajectory) is not a goal's cost
    extra = _row(w.situation, w.goal_set.goals[0], 0.01, init="trajectory:abc", key="nn")
    goals2, _ = situation_goals(w.situation, pd.concat([runs, pd.DataFrame([extra])]), w.goal_set)
    assert goals2["cost"].iloc[0] == pytest.approx(1.0)
    # runs of other geometry under the same id are not used: goal set, no costs, a note
    stale = runs.assign(situation_key="0" * 64)
    goals3, note3 = situation_goals(w.situation, stale, w.goal_set)
    assert goals3["cost"].isna().all() and "different geometry" in note3


def test_goals_picture_colours_best_and_worst(worlds, experience):
    w = worlds[0]
    goals, _ = situation_goals(w.situation, experience["runs"], w.goal_set)
    pic = goals_picture(w.situation, goals, "t")
    assert len(pic.configurations) == 1 + len(goals)
    tints = [c for _, c in pic.configurations[1:]]
    assert tints[0] == pytest.approx(BEST_RGBA)  # lowest cost
    ok = np.isfinite(goals["cost"].to_numpy(dtype=float))
    assert tints[int(np.flatnonzero(ok)[-1])] == pytest.approx(WORST_RGBA)
    uncoloured, note = situation_goals(w.situation, None, w.goal_set)
    pic2 = goals_picture(w.situation, uncoloured, "t", note)
    assert all(c == UNCOLOURED_RGBA for _, c in pic2.configurations[1:])
    assert pic2.notes and "uncoloured" in pic2.notes[0]


def test_choice_picture_shows_the_chosen_goal_beside_the_best(worlds, experience):
    w = worlds[0]
    goals, _ = situation_goals(w.situation, experience["runs"], w.goal_set)
    ioc = experience["experiment"].methods[0].choices.iloc[0]
    traj = np.linspace(np.asarray(w.situation.start), w.goal_set.goals[1].q, 16)
    pic = choice_picture(w.situation, goals, ioc, "ioc", traj, "t")
    tints = [c for _, c in pic.configurations]
    assert tints == [None, BEST_RGBA, CHOSEN_RGBA]
    np.testing.assert_allclose(pic.configurations[1][0], w.goal_set.goals[0].q)  # best: the cheapest goal
    np.testing.assert_allclose(pic.configurations[2][0], w.goal_set.goals[1].q)  # the chosen one
    assert pic.ghosts is not None and any("over the best" in label for label, _ in pic.legend)
    oracle = experience["experiment"].methods[1].choices.iloc[0]
    pic2 = choice_picture(w.situation, goals, oracle, "oracle", None, "t")
    assert [c for _, c in pic2.configurations] == [None, BEST_RGBA]  # chosen = best: drawn once


def test_choice_picture_says_when_the_run_failed_or_the_situation_was_excluded(worlds, experience):
    w = worlds[0]
    goals, _ = situation_goals(w.situation, experience["runs"], w.goal_set)
    ioc = experience["experiment"].methods[0].choices.iloc[0].copy()
    ioc["failed"], ioc["status"] = True, "diverged"
    pic = choice_picture(w.situation, goals, ioc, "ioc", None, "t")
    assert any("run failed (diverged)" in label for label, _ in pic.legend)
    excluded = ioc.copy()
    excluded["excluded"], excluded["chosen_yaw_index"] = "True", -1  # as read back from choices.csv
    pic = choice_picture(w.situation, goals, excluded, "ioc", None, "t")
    assert any("excluded" in n for n in pic.notes)
    assert [c for _, c in pic.configurations] == [None, BEST_RGBA]


def test_select_choice_errors_name_what_exists(experience):
    choices = pd.read_csv(experience["run_dir"] / "choices.csv")
    row = select_choice(choices, "ioc", "test/0", None, "choices.csv")
    assert row["variant"] == "data_efficient"
    assert select_choice(choices, "ioc:data_efficient", "test/0", None, "x")["method"] == "ioc"
    with pytest.raises(Exception, match="ioc:data_efficient, oracle"):
        select_choice(choices, "svm", "test/0", None, "choices.csv")
    with pytest.raises(Exception, match="made no choice in test/1"):
        select_choice(choices, "ioc", "test/1", None, "choices.csv")
    with pytest.raises(Exception, match="no experiment 'other'"):
        select_choice(choices, "ioc", "test/0", "other", "choices.csv")


def test_report_images(worlds, experience, robot, suite):
    with Store.open(experience["cache"]) as store:
        images = report_images({"test": worlds}, experience["runs"], [experience["experiment"]], store, robot,
                               suite, width=MIN_WIDTH, height=MIN_HEIGHT)
    assert set(images) == {"fig7_main.png", "fig4_scene.png"}
    pictures = {k: np.asarray(Image.open(io.BytesIO(v)).convert("RGB")) for k, v in images.items()}
    for img in pictures.values():
        assert img.shape == (MIN_HEIGHT, MIN_WIDTH, 3) and img.astype(float).var() > 200.0
    assert np.abs(pictures["fig7_main.png"].astype(int) - pictures["fig4_scene.png"].astype(int)).mean() > 1.0
    # the oracle (0 % by definition) is not the method pictured, though its loss is the lowest
    assert best_method(experience["experiment"]).method == "ioc"
    choice = representative_choice(experience["experiment"].methods[0].choices)
    assert choice["chosen_yaw_index"] == worlds[0].goal_set.goals[1].yaw_index


# ---------------------------------------------------------------------------------------------
# harness render
# ---------------------------------------------------------------------------------------------
def _cli(*args, env=None):
    from harness.cli import cli

    return CliRunner().invoke(cli, ["render", *map(str, args)], env=env, catch_exceptions=False)


def test_cli_bad_situation_index_exits_2(harness_cli, suite_path, tmp_path):
    out = tmp_path / "x.png"
    res = harness_cli("render", suite_path, "--split", "test", "--situation", "5", "--out", out)
    assert res.returncode == 2, res.stderr
    assert "situation 5 is out of range" in res.stderr and "2 situations" in res.stderr
    assert not out.exists()


def test_cli_input_errors_exit_2(suite_path, tmp_path):
    out = tmp_path / "x.png"
    res = _cli(suite_path, "--split", "nope", "--situation", "0", "--out", out)
    assert res.exit_code == 2 and "no split 'nope'" in res.output
    res = _cli(suite_path, "--split", "test", "--situation", "0", "--method", "ioc",
               "--run", tmp_path / "none",
               "--out", out)
    assert res.exit_code == 2 and "does not exist" in res.output
    res = _cli(suite_path, "--split", "test", "--situation", "0", "--out", tmp_path / "x.jpg")
    assert res.exit_code == 2 and "PNG" in res.output
    res = _cli(suite_path, "--split", "test", "--situation", "0", "--gui",
               env={"DISPLAY": "", "WAYLAND_DISPLAY": ""})
    assert res.exit_code == 2 and "needs a display" in res.output
    assert not out.exists()


def test_cli_renders_start_and_method_choice(suite_path, experience, tmp_path):
    start_png, method_png = tmp_path / "start.png", tmp_path / "ioc.png"
    res = _cli(suite_path, "--split", "test", "--situation", "0", "--run", experience["run_dir"],
               "--width", MIN_WIDTH, "--height", MIN_HEIGHT, "--out", start_png)
    assert res.exit_code == 0, res.output
    res = _cli(suite_path, "--split", "test", "--situation", "0", "--method", "ioc",
               "--run", experience["run_dir"], "--cache", experience["cache"],
               "--width", MIN_WIDTH, "--height", MIN_HEIGHT, "--out", method_png)
    assert res.exit_code == 0, res.output
    assert "3 robot configurations, 4 ghosts" in res.output
    a = np.asarray(Image.open(start_png).convert("RGB"))
    b = np.asarray(Image.open(method_png).convert("RGB"))
    assert a.shape == b.shape == (MIN_HEIGHT, MIN_WIDTH, 3)
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 1.0
    # without the run's costs, --goals still draws every goal, grey, and says why
    res = _cli(suite_path, "--split", "test", "--situation", "0", "--goals", "--run", tmp_path / "nothing",
               "--width", MIN_WIDTH, "--height", MIN_HEIGHT, "--out", tmp_path / "goals.png")
    assert res.exit_code == 0, res.output
    assert "goals uncoloured" in res.output


def test_gui_replays_the_trajectory(worlds, robot, monkeypatch):
    """The --gui code path, driven through a DIRECT client (no display here): the replayed robot
    ends at the trajectory's last waypoint."""
    import pybullet

    from harness.report import render_cli

    w = worlds[0]
    goals, _ = situation_goals(w.situation, None, w.goal_set)
    traj = np.linspace(np.asarray(w.situation.start), w.goal_set.goals[1].q, 8)
    choice = pd.Series({"chosen_yaw_index": w.goal_set.goals[1].yaw_index, "chosen_cost": np.nan})
    pic = choice_picture(w.situation, goals, choice, "m", traj, "t")
    monkeypatch.setattr(render_cli, "_has_display", lambda: True)
    monkeypatch.setattr(pybullet, "GUI", pybullet.DIRECT)
    shown = render_cli.show_gui(w.situation, robot, pic, step_s=0.0, replays=1)
    np.testing.assert_allclose(shown, traj[-1], atol=1e-9)


def test_cli_reads_goal_sets_from_its_cache(suite_path, tmp_path):
    """--cache is the run's cache for the goal sets too: render builds the world there, and what the
    cache holds is what it draws (no second cache elsewhere)."""
    import re

    cache = tmp_path / "cache"
    args = (suite_path, "--split", "test", "--situation", "0", "--goals", "--run", tmp_path / "nothing",
            "--cache", cache, "--width", MIN_WIDTH, "--height", MIN_HEIGHT, "--out", tmp_path / "goals.png")
    res = _cli(*args)
    assert res.exit_code == 0, res.output
    (entry,) = sorted((cache / "goalsets").glob("*.json"))  # situation 0 kept its first draw
    shown = int(re.search(r"(\d+) robot configurations", res.output).group(1))
    data = json.loads(entry.read_text())
    assert shown == 1 + len(data["goals"]) and len(data["goals"]) > 3  # the start and every goal
    data["goals"] = data["goals"][:3]
    entry.write_text(json.dumps(data))
    res = _cli(*args)
    assert res.exit_code == 0, res.output
    assert "4 robot configurations" in res.output


def test_the_report_modules_import_no_caller():
    """render draws, pictures decides what to draw, render_cli is the command: no import circle."""
    import ast
    from pathlib import Path

    import harness.report as report

    folder = Path(report.__file__).parent

    def imports(name):
        tree = ast.parse((folder / f"{name}.py").read_text())
        return {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}

    assert not {"harness.report.pictures", "harness.report.render_cli"} & imports("render")
    assert "harness.report.render_cli" not in imports("pictures")
