"""The optimizer's warm-up (plugins/optimizers/chomp.py ``warm_up``; harness/warmup.py): it leaves
no kernel for a run to compile, and its parts, compiled side by side into an empty cache, compile
each kernel once."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from harness_plugins.optimizers.chomp import Chomp, warm_up
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp

from harness.warmup import warm_up_parts
from tests.helpers import REPO

# the compiled entry points a run calls from Python, and what each has been compiled or loaded for
_SIGNATURES = """
import json
from numba.core.registry import CPUDispatcher
from harness_plugins.optimizers import chomp_kernel, covariant_numba
from harness.world import cull, kernels
def signatures():
    return {f"{m.__name__}.{k}": [str(s) for s in d.signatures] for m in (chomp_kernel, covariant_numba, cull, kernels)
            for k, d in vars(m).items() if isinstance(d, CPUDispatcher) and d.py_func.__module__ == m.__name__}
"""
_RUNS = """
import numpy as np
from harness.api import Problem
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot
from harness.world.scene import Box, Cylinder, Scene
from harness_plugins.optimizers.chomp import Chomp, warm_up
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp
warm_up("panda")
before = signatures()
robot = load_robot("panda")
scene = Scene(table=Box(size=(0.8, 1.2, 0.2), position=(0.75, 0.0, 0.1)),
              target=Cylinder(radius=0.03, height=0.2, position=(0.45, 0.0, 0.3)),
              obstacles=(Box(size=(0.06, 0.08, 0.25), position=(0.45, 0.3, 0.325)),
                         Cylinder(radius=0.04, height=0.3, position=(0.62, -0.2, 0.35))))
goal_set = build_goal_set(robot, scene, robot.nominal, n_yaw=8)
results = []
for cls in (GoalSetChomp, Chomp):
    for g in goal_set.goals[:2]:
        results.append(cls().solve(Problem(robot, scene, robot.nominal, g.q, goal_set.region)).status)
print(json.dumps({"before": before, "after": signatures(), "statuses": results}))
"""


def _python(code: str, env: dict | None = None) -> dict:
    out = subprocess.run([sys.executable, "-c", _SIGNATURES + code], check=False, cwd=REPO, capture_output=True,
                         text=True, timeout=900, env={**os.environ, **(env or {})})
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_after_the_warm_up_a_run_compiles_or_loads_no_further_kernel():
    """Every compiled function a run calls from Python was compiled (or loaded) by ``warm_up``,
    for the one signature a run uses; the self-collision culling, which only runs on segments
    the scene test clears, included."""
    got = _python(_RUNS)
    assert "error" not in got["statuses"]
    new = {k: v for k, v in got["after"].items() if v != got["before"][k]}
    assert new == {}
    assert got["before"]["harness.world.cull.self_segments"]
    assert _one_each(got["after"]), {k: v for k, v in got["after"].items() if len(v) > 1}


def test_the_parts_are_dealt_over_the_cores():
    assert GoalSetChomp.warm_up_parts == Chomp.warm_up_parts == ("descent", "check")
    assert warm_up_parts(GoalSetChomp, cores=2) == [["descent"], ["check"]]
    assert warm_up_parts(GoalSetChomp, cores=8) == [["descent"], ["check"]]
    assert warm_up_parts(GoalSetChomp, cores=1) == [[None]]

    class NoParts:
        @staticmethod
        def warm_up(robot_name):
            return 0.0

    assert warm_up_parts(NoParts, cores=2) == [[None]]
    with pytest.raises(ValueError, match="part must be one of"):
        warm_up("panda", "everything")


_PARTS = """
import time
from numba.core import event
compiled = {}
class _Listener(event.Listener):
    def on_start(self, ev):
        compiled.setdefault(part, []).append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass
event.register("numba:compile", _Listener())
from harness_plugins.optimizers.chomp import warm_up
for part in ("check", "descent"):
    warm_up("panda", part)
print(json.dumps({"compiled": compiled, "after": signatures()}))
"""


@pytest.mark.slow
def test_the_check_part_compiles_the_step_helpers_for_the_descent_part(tmp_path):
    """Into an empty cache, ``"check"`` first, then ``"descent"`` (in that order, the two processes
    of harness/warmup.py in the worst case for the descent): the descent loads the step helpers the
    check part compiled instead of compiling them for other argument types."""
    got = _python(_PARTS, {"NUMBA_CACHE_DIR": str(tmp_path)})
    helpers = {"_update", "_goal_residual", "grasp_residual_jacobian", "_projected_step", "_cholesky_solve",
               "_cholesky_solve_small"}
    assert helpers <= set(got["compiled"]["check"])
    assert {"descend", "_evaluate", "obstacle_cost_and_gradient"} <= set(got["compiled"]["descent"])
    assert not helpers & set(got["compiled"]["descent"]), got["compiled"]["descent"]
    assert _one_each(got["after"]), {k: v for k, v in got["after"].items() if len(v) > 1}


def _one_each(signatures: dict) -> bool:
    """One specialisation per kernel, the shared SDF helpers of harness.world.kernels included:
    every caller hands them the same numba types since 30480e3 (the obstacle kernel, the collision
    check and the features all pass read-only scene arrays; tests/world/test_kernel_types.py)."""
    return all(len(v) <= 1 for v in signatures.values())
