"""A few real Goal Set CHOMP runs through the whole experience path (world model, plugin, store)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from harness.executors import make_executor
from harness.experience import build_experience, make_spec
from harness.store import Store

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def real_specs():
    from harness.plugins import get_plugin_manager
    from harness.suite import SplitSpec
    from harness.world.goalset import build_goal_set
    from harness.world.robot import load_robot
    from harness.world.situations import sample_situations

    plugins = get_plugin_manager()
    robot = load_robot("panda")
    specs = []
    for situation in sample_situations("train", SplitSpec(count=2, seed=11), robot):
        goal_set = build_goal_set(robot, situation.scene(), np.asarray(situation.start), n_yaw=8, seed=0)
        specs += [make_spec(situation, g, 0.0, "goalset_chomp", {"n_waypoints": 32, "max_iterations": 60},
                            plugins) for g in goal_set.goals[:3]]
    assert len(specs) >= 2
    return robot, specs


def test_real_runs_are_stored_and_identical_serial_and_in_two_workers(real_specs, tmp_path):
    robot, specs = real_specs
    tables = {}
    for kind, workers in (("serial", None), ("process", 2)):
        with Store.open(tmp_path / kind) as store, make_executor(kind, workers=workers) as ex:
            table, summary = build_experience(specs, store, ex, progress=False)
            assert summary.optimizer_runs == len(specs)
            for spec, row in zip(specs, table.itertuples()):
                traj = store.load_trajectory(row.run_key)
                assert traj.shape == (32, robot.n_dof)
                np.testing.assert_allclose(traj[0], spec.situation["start"], atol=1e-12)
        assert table["status"].isin(["converged", "max_iterations"]).all(), table[["status", "error"]]
        assert np.isfinite(table["cost"]).all() and np.isfinite(table["final_yaw"]).all()
        np.testing.assert_allclose(table["cost"], table["cost_prior"] + table["cost_obstacle"], rtol=1e-9)
        tables[kind] = table
    cols = ["run_key", "cost", "cost_prior", "cost_obstacle", "status", "iterations", "final_yaw", "goal_q",
            "collision_free", "checksum"]
    pd.testing.assert_frame_equal(tables["serial"][cols], tables["process"][cols], check_exact=True)
