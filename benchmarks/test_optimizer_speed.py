"""Optimizer speed (docs/design.md §8, issue 4 item 6): measured here, never asserted.

Panda with its full sphere model (59 spheres), 64 waypoints, a cluttered table-top scene (the
suite's table, a bottle, three obstacles around it), Goal Set CHOMP with default parameters.

- ``test_iteration_reference`` / ``test_iteration_fast``: one iteration -- cost, gradient and the
  Goal Set CHOMP update -- on the same trajectory (the straight line to a goal), by the plain
  reference (pinocchio per waypoint, Python update) and by the compiled path that runs use
  (:func:`harness_plugins.optimizers.covariant_numba.one_iteration`). Target: fast >= 100x.
- ``test_goalset_chomp_run``: ``GoalSetChomp().solve`` from the straight line, cycling over the
  situation's goals (result includes the python-fcl check of the densely interpolated
  trajectory); ``test_goalset_chomp_descent`` the same without that check. Targets: median <= 20 ms
  (issue 14), <= 6 ms with the check at most 25 % of it (issue 19 item 1).
- ``test_obstacle_kernel_against_frozen``: the obstacle kernel against its frozen predecessor
  (``tests/optimizers/frozen_kernel.py``, the kernel before the waypoint-vectorised restructure;
  the same bits, tested), per call on the straight lines and on the runs' final trajectories,
  the two alternated in one process so that other load hits both alike.
- ``test_clearance_memo_along_descents``: the obstacle kernel along the recorded iterates of the
  benchmark's descents with its memo of clear placements kept between calls (as a descent keeps it)
  against the memo emptied before every call, alternated in one process.
- ``test_numba_cold_start``: a fresh process compiling every kernel into an empty cache, against
  one loading them from the cache.
- ``test_kinematics_with_sincos``: :func:`~harness_plugins.optimizers.chomp_kernel.chain_poses`
  (one libm ``sincos`` per joint angle, :func:`harness.world.kernels.sincos`) against the same
  kinematics with the angle loop it had before, ``np.cos`` and ``np.sin`` apart (LLVM vectorises
  that loop into separate calls), alternated in one process; both give the same bits.

A summary (ratio, per-iteration cost inside runs, cold start) is printed after the module.
Run with ``python -m pytest benchmarks/test_optimizer_speed.py --benchmark-only -q``.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest
from harness_plugins.optimizers.chomp_kernel import FastObstacleCost
from harness_plugins.optimizers.chomp_reference import ReferenceObstacleCost
from harness_plugins.optimizers.covariant_numba import (
    grasp_arguments,
    metric_arguments,
    one_iteration,
    scratch,
)
from harness_plugins.optimizers.goalset_chomp import GoalConstraint, GoalSetChomp, projected_step
from harness_plugins.optimizers.trajectory import smoothness_metric, straight_line

from harness.api import Problem
from harness.world.goalset import build_goal_set
from harness.world.robot import load_robot

RESULTS: dict[str, float] = {}


@pytest.fixture(scope="module")
def setup(request, cluttered_scene):
    robot = load_robot("panda")
    scene = cluttered_scene
    goal_set = build_goal_set(robot, scene, robot.nominal, n_yaw=16)
    assert goal_set.goals, "the benchmark scene must leave some goals"
    optimizer = GoalSetChomp()
    problems = [Problem(robot, scene, robot.nominal, g.q, goal_set.region) for g in goal_set.goals]
    # the iteration benchmarks use the straight line with the highest obstacle cost
    field = FastObstacleCost(robot, scene, optimizer.collision_clearance, optimizer.include_target)
    lines = [straight_line(p.start, p.goal, optimizer.n_waypoints) for p in problems]
    worst = int(np.argmax([field(x)[0] for x in lines]))
    optimizer.solve(problems[0])  # warm: numba cache loaded, collision checker built
    request.config.pluginmanager.register(_Summary(), "optimizer-speed-summary")
    return {"robot": robot, "scene": scene, "region": goal_set.region, "problems": problems,
            "xi": lines[worst], "optimizer": optimizer, "field": field}


def _params(optimizer):
    return optimizer.smoothness_cost_weight, optimizer.obstacle_cost_weight, optimizer.learning_rate


def _reference_iteration(setup):
    robot, opt = setup["robot"], setup["optimizer"]
    ref = ReferenceObstacleCost(robot, setup["scene"], opt.collision_clearance, opt.include_target)
    metric = smoothness_metric(opt.n_waypoints, True)
    lam, w, rate = _params(opt)

    def iteration():
        xi = setup["xi"].copy()
        f_obs, g_obs = ref(xi)
        grad = lam * metric.gradient(xi)[metric.free] + w * g_obs[metric.free]
        step = projected_step(metric, GoalConstraint(robot, setup["region"]), robot.lower, robot.upper)
        delta = step(xi, metric.A_inv @ grad, rate)
        delta *= min(1.0, opt.joint_update_limit / np.max(np.abs(delta)))
        xi[metric.free] = np.clip(xi[metric.free] + delta, robot.lower, robot.upper)
        return lam * metric.cost(xi) + w * f_obs, xi

    return iteration


def _fast_iteration(setup):
    robot, opt, field = setup["robot"], setup["optimizer"], setup["field"]
    metric = smoothness_metric(opt.n_waypoints, True)
    lam, w, rate = _params(opt)
    chol_l, chol_m, a_col = metric_arguments(metric)
    grasp = grasp_arguments(robot, setup["region"])
    args = (field.args, lam, w, rate, opt.joint_update_limit, robot.lower, robot.upper, chol_l, chol_m, a_col,
            True, grasp)
    xi = setup["xi"].copy()
    work = scratch(xi, field.args, True)  # once per run in descend

    def iteration():
        xi[:] = setup["xi"]
        one_iteration(xi, *args, work)
        return xi

    return iteration


def test_iteration_reference(benchmark, setup):
    iteration = _reference_iteration(setup)
    benchmark.pedantic(iteration, rounds=15, iterations=1, warmup_rounds=1)
    RESULTS["reference"] = benchmark.stats.stats.median


def test_iteration_fast(benchmark, setup):
    iteration = _fast_iteration(setup)
    benchmark.pedantic(iteration, rounds=2000, iterations=1, warmup_rounds=10)
    RESULTS["fast"] = benchmark.stats.stats.median
    # the same update as the reference's
    RESULTS["max_update_difference"] = float(np.max(np.abs(iteration() - _reference_iteration(setup)()[1])))
    # the machine is shared: alternate the two so that both see the same load
    ref, fast = _reference_iteration(setup), iteration
    ref_times, fast_times = [], []
    for _ in range(15):
        t0 = time.perf_counter()
        ref()
        t1 = time.perf_counter()
        for _ in range(50):
            fast()
        t2 = time.perf_counter()
        ref_times.append(t1 - t0)
        fast_times.append((t2 - t1) / 50)
    RESULTS["interleaved_ratio"] = float(np.median(ref_times) / np.median(fast_times))
    benchmark.extra_info["interleaved_ratio"] = RESULTS["interleaved_ratio"]


def test_goalset_chomp_run(benchmark, setup, monkeypatch):
    from harness_plugins.optimizers import covariant_numba

    opt, problems = setup["optimizer"], itertools.cycle(setup["problems"])
    results, outside = [], []
    # the compiled loop's own time, so that what each run spends around it (setup, the final
    # projection, the python-fcl check, the result) is measured on the same runs
    compiled, loop_s = covariant_numba.descend, [0.0]

    def timed_descend(*args):
        t0 = time.perf_counter()
        out = compiled(*args)
        loop_s[0] = time.perf_counter() - t0
        return out

    monkeypatch.setattr(covariant_numba, "descend", timed_descend)

    def run():
        t0 = time.perf_counter()
        results.append(opt.solve(next(problems)))
        outside.append(time.perf_counter() - t0 - loop_s[0])

    benchmark.pedantic(run, rounds=6 * len(setup["problems"]), iterations=1)
    RESULTS["run"] = benchmark.stats.stats.median
    RESULTS["run_outside_loop"] = float(np.median(outside))
    its = np.array([r.iterations for r in results])
    RESULTS["run_iterations_median"] = float(np.median(its))
    RESULTS["run_iterations_max"] = float(its.max())
    RESULTS["run_converged"] = float(np.mean([r.status == "converged" for r in results]))
    RESULTS["run_collision_free"] = float(np.mean([r.collision_free for r in results]))
    benchmark.extra_info.update({k: v for k, v in RESULTS.items() if k.startswith("run_")})


def test_goalset_chomp_descent(benchmark, setup):
    """The same runs without the final python-fcl check (the optimizer's own share)."""
    opt, problems = setup["optimizer"], itertools.cycle(setup["problems"])
    evaluations = []

    def run():
        p = next(problems)
        t0 = time.perf_counter()
        r = opt.descend(p, opt.initial_trajectory(p))
        evaluations.append((r.iterations, time.perf_counter() - t0))

    benchmark.pedantic(run, rounds=6 * len(setup["problems"]), iterations=1)
    RESULTS["descent"] = benchmark.stats.stats.median
    # wall time = fixed + iterations x per-iteration (the fixed part: initial trajectory, the
    # first evaluation, the region check, the final goal projection and re-evaluation)
    its, walls = np.array(evaluations, dtype=float).T
    slope, intercept = np.polyfit(its, walls, 1)
    RESULTS["per_iteration_in_runs"], RESULTS["fixed_per_run"] = float(slope), float(intercept)


def test_obstacle_kernel_against_frozen(benchmark, setup):
    from tests.optimizers.frozen_kernel import FrozenObstacleCost

    opt, field = setup["optimizer"], setup["field"]
    frozen = FrozenObstacleCost(field)
    trajectories = [straight_line(p.start, p.goal, opt.n_waypoints) for p in setup["problems"]]
    trajectories += [np.ascontiguousarray(opt.solve(p).trajectory) for p in setup["problems"]]
    frozen(trajectories[0])  # compiled (or loaded from numba's cache) outside the timing

    def sweep(kernel):
        for xi in trajectories:
            kernel(xi)

    benchmark.pedantic(sweep, args=(field,), rounds=50, iterations=1, warmup_rounds=2)
    RESULTS["kernel_new"], RESULTS["kernel_frozen"], RESULTS["kernel_ratio"] = _alternated(
        lambda: sweep(field), lambda: sweep(frozen), rounds=30, per=len(trajectories))
    benchmark.extra_info["new_over_frozen"] = RESULTS["kernel_ratio"]


def _alternated(fast, reference, rounds: int, per: int) -> tuple[float, float, float]:
    """``reference()`` then ``fast()``, ``rounds`` times in turn in this process (so that other load
    hits both alike): the median time of each per one of its ``per`` calls, and the median of
    their ratio fast/reference."""
    fast_times, reference_times = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        reference()
        t1 = time.perf_counter()
        fast()
        t2 = time.perf_counter()
        reference_times.append((t1 - t0) / per)
        fast_times.append((t2 - t1) / per)
    ratio = np.median(np.array(fast_times) / np.array(reference_times))
    return float(np.median(fast_times)), float(np.median(reference_times)), float(ratio)


def test_clearance_memo_along_descents(benchmark, setup):
    """The obstacle kernel along the iterates of the benchmark's descents (recorded once), with its
    memo of clear placements kept from call to call as a descent keeps it (the fast path), against
    the same kernel with the memo emptied before every call (the plain reference: every sphere in
    reach looked at), alternated in one process. The same bits either way (tested,
    tests/optimizers/test_kernel_bits.py)."""
    from harness_plugins.optimizers.chomp_kernel import obstacle_cost_and_gradient, workspace

    opt, field, robot = setup["optimizer"], setup["field"], setup["robot"]
    recorded = []
    for p in setup["problems"]:
        iterates = []

        def recording(xi, iterates=iterates):
            iterates.append(np.ascontiguousarray(xi).copy())
            return field(xi)

        GoalSetChomp(fused=False).descend(p, opt.initial_trajectory(p), field=recording)
        recorded.append(iterates)
    S = len(robot.chain.sphere_radius)
    calls = sum(len(r) for r in recorded)

    def sweep(keep_memo: bool) -> None:
        for iterates in recorded:
            T, n = iterates[0].shape
            work, grad = workspace(T, n, S), np.empty((T, n))
            V, Vg = work[7], work[9]  # the slacks of clearance_memo: <= 0 is an empty memo
            for xi in iterates:
                if not keep_memo:
                    V.fill(-1.0)
                    Vg.fill(-1.0)
                obstacle_cost_and_gradient(xi, *field.args, grad, *work)

    benchmark.pedantic(sweep, args=(True,), rounds=10, iterations=1, warmup_rounds=1)
    RESULTS["memo_kept"], RESULTS["memo_emptied"], RESULTS["memo_ratio"] = _alternated(
        lambda: sweep(True), lambda: sweep(False), rounds=10, per=calls)
    RESULTS["memo_calls"] = calls
    benchmark.extra_info["kept_over_emptied"] = RESULTS["memo_ratio"]


_COLD = """
import time
t0 = time.perf_counter()
import numpy as np
from harness.api import Problem
from harness.world.robot import load_robot
from harness.world.goalset import grasp_region_for
from harness.world.scene import Box, Cylinder, Scene
from harness_plugins.optimizers.goalset_chomp import GoalSetChomp, project_goal
robot = load_robot("panda")
scene = Scene(Box((0.8, 1.2, 0.2), (0.75, 0.0, 0.1)), Cylinder(0.03, 0.2, (0.55, 0.05, 0.3)))
region = grasp_region_for(scene, 0.0, robot)
goal, _ = project_goal(robot, region, robot.nominal, max_iterations=200)
t1 = time.perf_counter()
GoalSetChomp(max_iterations=3).descend(Problem(robot, scene, robot.nominal, goal, region),
                                       np.linspace(robot.nominal, goal, 64))
print(t1 - t0, time.perf_counter() - t1)
"""


def _first_call(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _COLD], env=env, capture_output=True, text=True, check=True)
    setup_s, first_s = map(float, out.stdout.split())
    return setup_s, first_s


def test_numba_cold_start(benchmark):
    with tempfile.TemporaryDirectory() as cache:
        def cold_then_warm():
            RESULTS["cold_first_call"] = _first_call(cache)[1]   # empty cache: compiles
            RESULTS["warm_first_call"] = _first_call(cache)[1]   # the cache just written

        benchmark.pedantic(cold_then_warm, rounds=1, iterations=1)


class _Summary:
    """Prints the figures after pytest-benchmark's table (a pytest_terminal_summary hook)."""

    def pytest_terminal_summary(self, terminalreporter):
        _summary(terminalreporter)


def _summary(tr):
    if "fast" not in RESULTS:
        return
    ms = lambda s: f"{1e3 * s:.2f} ms"
    lines = ["", "optimizer speed summary (medians)"]
    if "reference" in RESULTS:
        lines.append(f"  iteration: reference {ms(RESULTS['reference'])}, fast {1e6 * RESULTS['fast']:.1f} us, "
                     f"ratio {RESULTS['reference'] / RESULTS['fast']:.0f}x (target >= 100x)")
    if "interleaved_ratio" in RESULTS:
        lines.append(f"  ratio with the two alternating (same load): {RESULTS['interleaved_ratio']:.0f}x")
    if "max_update_difference" in RESULTS:
        lines.append(f"  fast and reference updates differ by at most {RESULTS['max_update_difference']:.1e} rad")
    if "run" in RESULTS:
        lines.append(f"  Goal Set CHOMP run (solve, incl. python-fcl check): {ms(RESULTS['run'])} (target <= 6 ms, issue 19); "
                     f"iterations median {RESULTS['run_iterations_median']:.0f}, max {RESULTS['run_iterations_max']:.0f}; "
                     f"converged {RESULTS['run_converged']:.0%}, collision free {RESULTS['run_collision_free']:.0%}")
        lines.append(f"  of a run, outside the compiled loop (setup, final projection, python-fcl check, result): "
                     f"{ms(RESULTS['run_outside_loop'])} median")
    if "descent" in RESULTS:
        lines.append(f"  optimisation alone (no collision check): {ms(RESULTS['descent'])} = "
                     f"{ms(RESULTS['fixed_per_run'])} fixed + {1e6 * RESULTS['per_iteration_in_runs']:.1f} us "
                     f"per iteration (least squares over the runs)")
    if "run" in RESULTS and "descent" in RESULTS:
        check = RESULTS["run"] - RESULTS["descent"]
        lines.append(f"  the final python-fcl check, run minus optimisation: {ms(check)} = {check / RESULTS['run']:.0%} of "
                     f"a run (target <= 25 %; measured directly in benchmarks/test_collision_check_bench.py)")
    if "kernel_ratio" in RESULTS:
        lines.append(f"  obstacle kernel per call (FastObstacleCost, Python call included): {1e6 * RESULTS['kernel_new']:.1f} us "
                     f"against {1e6 * RESULTS['kernel_frozen']:.1f} us for the frozen pre-restructure kernel, alternated: "
                     f"new/frozen {RESULTS['kernel_ratio']:.3f}")
    if "memo_ratio" in RESULTS:
        lines.append(f"  the kernel's clearance memo along the descents ({RESULTS['memo_calls']} calls, Python call "
                     f"included): {1e6 * RESULTS['memo_kept']:.1f} us kept against {1e6 * RESULTS['memo_emptied']:.1f} us "
                     f"emptied before every call, alternated: kept/emptied {RESULTS['memo_ratio']:.3f}")
    if "kinematics_sincos_us" in RESULTS:
        lines.append(f"  kinematics of 64 waypoints (chain_poses): {RESULTS['kinematics_sincos_us']:.2f} us with one sincos "
                     f"per angle against {RESULTS['kinematics_two_calls_us']:.2f} us with sin and cos apart, alternated: "
                     f"{RESULTS['kinematics_two_calls_us'] / RESULTS['kinematics_sincos_us']:.2f}x, the same bits")
    if "cold_first_call" in RESULTS:
        lines.append(f"  numba: first call compiling into an empty cache {RESULTS['cold_first_call']:.1f} s, "
                     f"from the cache {RESULTS['warm_first_call']:.2f} s")
    for line in lines:
        tr.write_line(line)


def _chain_poses_two_calls():
    """chain_poses with its former angle loop (np.cos and np.sin apart), compiled on demand: the
    plain reference of test_kinematics_with_sincos."""
    import inspect
    import textwrap

    from harness_plugins.optimizers import chomp_kernel
    from numba import njit

    source = textwrap.dedent(inspect.getsource(chomp_kernel.chain_poses.py_func))
    fused = "sin_q[k, t], cos_q[k, t] = sincos(xi[t, k])"
    assert fused in source, "chain_poses' angle loop changed: update this reference"
    source = source.replace(fused, "cos_q[k, t] = np.cos(xi[t, k])\n            sin_q[k, t] = np.sin(xi[t, k])")
    source = source[source.index("def "):]  # without the decorator
    namespace = {"np": np}
    exec(compile(source, "<chain_poses, two calls>", "exec"), namespace)  # noqa: S102 - our own source, one line changed
    return njit(error_model="numpy")(namespace["chain_poses"])


def test_kinematics_with_sincos(benchmark, setup):
    from harness_plugins.optimizers.chomp_kernel import chain_arguments, chain_poses
    from numba import njit

    reference = _chain_poses_two_calls()
    xs = np.array([straight_line(p.start, p.goal, setup["optimizer"].n_waypoints) for p in setup["problems"]])
    parent, placement, axis = chain_arguments(setup["robot"])
    n_way, n = xs.shape[1], xs.shape[2]
    out = {f: (np.empty((n, 3, 3, n_way)), np.empty((n, 3, n_way)), np.empty((n, 3, n_way))) for f in ("new", "ref")}

    def looped(f):
        @njit
        def many(xs, parent, placement, axis, R, O, Z, reps):
            for _ in range(reps):
                for i in range(xs.shape[0]):
                    f(xs[i], parent, placement, axis, R, O, Z)
        return many

    new, ref = looped(chain_poses), looped(reference)
    new(xs, parent, placement, axis, *out["new"], 1)
    ref(xs, parent, placement, axis, *out["ref"], 1)
    assert all(np.array_equal(a, b) for a, b in zip(out["new"], out["ref"]))  # the same bits
    per = 200

    def fast():
        new(xs, parent, placement, axis, *out["new"], per)

    def plain():
        ref(xs, parent, placement, axis, *out["ref"], per)

    fast_s, plain_s, _ = _alternated(fast, plain, rounds=15, per=1)
    calls = per * len(xs)
    RESULTS["kinematics_sincos_us"], RESULTS["kinematics_two_calls_us"] = 1e6 * fast_s / calls, 1e6 * plain_s / calls
    benchmark.extra_info.update(sincos_us=RESULTS["kinematics_sincos_us"], two_calls_us=RESULTS["kinematics_two_calls_us"])
    benchmark.pedantic(fast, rounds=5, iterations=1)
