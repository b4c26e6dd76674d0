"""``harness run``: suite -> situations -> goal sets -> experience -> features -> methods -> outputs.

Each stage is a function of its inputs and the suite's seeds (docs/design.md §2). Only the experience
(optimizer runs) and the goal sets (IK) are cached; everything after them is recomputed.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from harness.collector import freeze_imports
from harness.api import RUN_ERROR_STATUSES, GoalTable, learner_grid, learner_variants, optimizer_n_waypoints
from harness.errors import EXIT_FAILED, EXIT_OK, BadInputError
from harness.evaluation import BatchRunner
from harness.executors import Counting
from harness.plugins import PluginManager, get_plugin_manager
from harness.progress import StageProgress, Waiting, current_stage
from harness.offload import render_process
from harness.suite import Suite, load_suite
from harness.worlds import World, build_worlds  # noqa: F401 (re-exported)

log = logging.getLogger("harness")



@dataclass
class RunResult:
    exit_code: int
    out_dir: Path
    leaderboard: dict = field(default_factory=dict)
    shard: dict | None = None  # `--shard K/N`: what the shard computed (harness/shards.py); no leaderboard


# ---------------------------------------------------------------------------------------------
# The run
# ---------------------------------------------------------------------------------------------
def _optimizer_params(suite: Suite, plugins: PluginManager) -> dict:
    factory = plugins.get("optimizers", suite.optimizer.plugin).factory
    try:
        factory(**suite.optimizer.params)
    except TypeError as exc:
        raise BadInputError(f"optimizer {suite.optimizer.plugin!r}: bad parameters: {exc}") from None
    return dict(suite.optimizer.params)


def _feature_plugins(suite: Suite, plugins: PluginManager) -> list[tuple[str, Any]]:
    out = []
    for ref in suite.features.plugins:
        try:
            out.append((ref.plugin, plugins.create("features", ref.plugin, **ref.params)))
        except TypeError as exc:
            raise BadInputError(f"feature plugin {ref.plugin!r}: bad parameters: {exc}") from None
    return out


def _n_waypoints(suite: Suite, plugins: PluginManager) -> int:
    opt = plugins.create("optimizers", suite.optimizer.plugin, **suite.optimizer.params)
    return optimizer_n_waypoints(opt)


def run_suite(suite_path, out_dir=None, cache_dir=None, executor: str = "process", workers=None,
              scheduler=None, fresh: bool = False, plugins: PluginManager | None = None,
              shard=None) -> RunResult:
    from harness.evaluation import pool_replications
    from harness.executors import make_executor
    from harness.report import write_outputs
    from harness.store import Store, default_cache_dir
    from harness.warmup import KernelWarmUp
    from harness.world.robot import available_robots, load_robot

    t0 = time.monotonic()
    plugins = plugins or get_plugin_manager()
    suite = load_suite(suite_path, plugins=plugins)  # nothing runs while the suite is invalid
    if suite.robot not in available_robots():
        raise BadInputError(f"{suite_path}: unknown robot {suite.robot!r}; known: {', '.join(available_robots())}")
    opt_params = _optimizer_params(suite, plugins)
    feature_plugins = _feature_plugins(suite, plugins)
    method_factories = _method_plan(suite, plugins)
    out = Path(out_dir) if out_dir else Path("runs") / suite.name
    cache = Path(cache_dir) if cache_dir else default_cache_dir()

    stages: dict[str, float] = {}
    clock = [time.monotonic()]

    def stage(name: str) -> None:
        now = time.monotonic()
        stages[name] = round(now - clock[0], 2)
        clock[0] = now
        log.info("stage %s: %.1f s", name, stages[name])
        freeze_imports()  # what the stage imported leaves the collector's scans (the harness command only)

    robot = load_robot(suite.robot)
    store = Store.open(cache)
    reps: list[_Replication] = []
    # the render process, if pictures are drawn, lives until the outputs are written: they are
    # drawn there while the later replications run and the driver writes the leaderboard and the
    # figures (harness/offload.py)
    with contextlib.ExitStack() as renders:
        try:
            images = None
            pictures = shard is None and suite.report.render and suite.report.figures
            with make_executor(executor, workers=workers, scheduler=scheduler) as ex:
                ex.start_workers()  # they start up while this process checks numba's cache below
                # the optimizer's kernels compile in the background while the goal sets are built
                warm = KernelWarmUp(suite.optimizer.plugin, plugins.get("optimizers", suite.optimizer.plugin).origin,
                                    suite.robot, ex).start()
                try:
                    for r in range(suite.replications):
                        if suite.replications > 1:
                            log.info("replication %d of %d", r + 1, suite.replications)
                        reps.append(_replicate(replication_suite(suite, r), r, robot, cache, store, ex, fresh, plugins,
                                               opt_params, feature_plugins, method_factories, stage, shard, warm))
                        if r == 0 and pictures:
                            from harness.report.pictures import report_images

                            # pictures show situations of replication 0 (situation ids repeat across
                            # replications): drawn in the render process while the other replications
                            # run, they fill the moments a stage leaves a core idle instead of holding
                            # up the end of the run; write_outputs records their drawing time as the
                            # stage "renders"
                            renders.enter_context(render_process())
                            images = report_images(reps[0].worlds, reps[0].runs, reps[0].experiments, store,
                                                   robot, suite)
                finally:
                    warm.stop()
            if shard is not None:  # a CI-matrix shard stops after its slice of the experience
                from harness.shards import write_shard_summary

                done = write_shard_summary(out, suite, shard, [rep.summary for rep in reps])
                shard_errors = sum(v for k, v in done["failures"].items() if k in RUN_ERROR_STATUSES)
                return RunResult(exit_code=EXIT_FAILED if shard_errors else EXIT_OK, out_dir=out, shard=done)
            first = reps[0]
            experiments = [pool_replications([rep.experiments[i] for rep in reps]) for i in range(len(suite.experiments))]
            # the files written, the figures and pictures waited for: a stage of its own on the terminal
            progress = renders.enter_context(StageProgress("outputs", unit="files"))
            renders.enter_context(current_stage(progress))
            from harness.report.explore import collect_report_data  # report browser, OMPL progress

            report_data = collect_report_data(first.worlds, first.runs, first.experiments, store, robot, suite, images,
                                              history_experiments=experiments)
        finally:
            store.close()

        summaries = [rep.summary for rep in reps]
        failures: dict[str, int] = {}
        for sm in summaries:
            for k, v in dict(sm.failures).items():
                failures[k] = failures.get(k, 0) + v
        dataset = {
            "situations": {split: len(ws) for split, ws in first.worlds.items()},
            "optimizer_runs": sum(sm.optimizer_runs for sm in summaries),
            "cached_runs": sum(sm.cached_runs for sm in summaries),
            "wall_s": round(time.monotonic() - t0, 2),
            "experience_wall_s": round(sum(sm.wall_s for sm in summaries), 2),
            "failures": failures,
            "stages_s": stages,
            "noise_floor_pct": first.noise_floor,
            "replications": suite.replications,
        }
        runs = _stack([rep.runs for rep in reps])
        table = _stack([rep.table for rep in reps])
        leaderboard = write_outputs(out, suite, str(suite_path), experiments, runs, table, dataset,
                                    figures=suite.report.figures, extra_images=images, report_data=report_data)
    failed = (sum(v for k, v in failures.items() if k in RUN_ERROR_STATUSES)
              + sum(m.error is not None for e in experiments for m in e.methods))
    return RunResult(exit_code=EXIT_FAILED if failed else EXIT_OK, out_dir=out, leaderboard=leaderboard)


# ---------------------------------------------------------------------------------------------
# Replications (issue 15 item 2)
# ---------------------------------------------------------------------------------------------
def replication_seed(seed: int, replication: int) -> int:
    """The seed of a split in ``replication``: the suite's own seed for replication 0 (so existing
    caches and baselines stay valid), else the first 32-bit word of ``SeedSequence([seed, r])`` —
    independent streams per (split seed, replication), the same on every machine."""
    if replication == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(replication)]).generate_state(1, dtype=np.uint32)[0])


def replication_suite(suite: Suite, replication: int) -> Suite:
    """The suite with every sampled split's seed replaced by :func:`replication_seed` (replication 0:
    itself); a split read from a situations file is the same in every replication."""
    if replication == 0:
        return suite
    splits = {name: spec if spec.fixed else spec.model_copy(update={"seed": replication_seed(spec.seed, replication)})
              for name, spec in suite.splits.items()}
    return suite.model_copy(update={"splits": splits})


@dataclass
class _Replication:
    worlds: dict
    runs: pd.DataFrame
    summary: Any
    table: pd.DataFrame
    experiments: list
    noise_floor: dict | None


def _stack(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """Replications' tables one under the other, a ``replication`` column telling them apart."""
    if len(frames) == 1:
        return frames[0]
    return pd.concat([f.assign(replication=r) for r, f in enumerate(frames)], ignore_index=True)


def _replicate(suite: Suite, replication: int, robot, cache: Path, store, ex, fresh: bool, plugins,
               opt_params: dict, feature_plugins, method_factories, stage, shard=None, warm=None) -> _Replication:
    """Situations -> goal sets -> experience -> features -> methods for one replication's suite."""
    from harness.experience import build_experience, make_spec, optimizer_identity
    from harness.features import build_feature_table

    tag = f"[replication {replication}] " if replication else ""
    grasp_height = suite.task.goal_set.grasp_height
    with StageProgress("goal sets", unit="situations") as progress:
        worlds = build_worlds(suite, robot, cache, executor=Counting(ex, progress))
    stage(_stage_name("situations_and_goal_sets", replication))
    redrawn = sum(w.redraws > 0 for ws in worlds.values() for w in ws)
    if redrawn:
        log.info("%s%d situations were redrawn for having fewer than %d goals", tag, redrawn,
                 suite.task.goal_set.min_goals)
    identity = optimizer_identity(plugins, suite.optimizer.plugin, opt_params)  # once, not per run
    specs = [
        make_spec(w.situation, goal, grasp_height, suite.optimizer.plugin, opt_params, plugins, identity=identity)
        for split in worlds for w in worlds[split] for goal in w.goal_set.goals
    ]
    if shard is not None:
        from harness.shards import shard_specs

        specs = shard_specs(specs, shard)
    if warm is not None:
        warm.before_runs(specs, store, fresh)
    n_waypoints = _n_waypoints(suite, plugins)
    # the features depend on the worlds alone: a driver thread computes them while the workers run
    # the experience, instead of after it with the workers idle (docs/design.md §2); a shard
    # computes its slice of the experience and nothing after it
    features_meanwhile = contextlib.nullcontext() if shard is not None else _in_background(
        build_feature_table, [(w.situation, w.scene, w.goal_set) for split in worlds for w in worlds[split]],
        robot, feature_plugins, n_waypoints)
    with features_meanwhile as features_job:
        runs, summary = build_experience(specs, store, ex, fresh=fresh, timeout_s=suite.execution.timeout_s,
                                         retries=suite.execution.retries)
        stage(_stage_name("experience", replication))
        if shard is not None:
            return _Replication(worlds, runs, summary, runs, [], None)
        noise_floor = None
        if replication == 0:  # the optimizer's noise is a property of the optimizer, measured once
            from harness.noise_floor import measure_noise_floor

            noise_floor = measure_noise_floor(runs, worlds, suite, opt_params, plugins, store, ex, n_waypoints,
                                              seed=suite.report.seed)
            stage("noise_floor")
        with Waiting("features", "computing the goal features (a first run compiles the feature kernel)"):
            features = features_job.result()
    table = features.merge(
        runs.drop(columns=[c for c in ("split", "yaw") if c in runs.columns]),
        on=["situation_id", "yaw_index"], how="left", validate="one_to_one",
    )
    stage(_stage_name("features", replication))
    runner = _StoreRunner(worlds, suite, opt_params, plugins, store, ex)
    experiments = [
        _run_experiment(exp, suite, table, plugins, method_factories, runner, store, replication, ex)
        for exp in suite.experiments
    ]
    stage(_stage_name("methods", replication))
    return _Replication(worlds, runs, summary, table, experiments, noise_floor)


@contextlib.contextmanager
def _in_background(fn, *args):
    """``fn(*args)`` in a daemon thread of its own; yields its future (``.result()`` re-raises what
    it raised). Leaving the block early (an error, Ctrl-C) waits for nothing, not even at the
    interpreter's exit (a daemon thread): the call computes nothing that is kept."""
    import threading
    from concurrent.futures import Future

    future: Future = Future()

    def call() -> None:
        if not future.set_running_or_notify_cancel():
            return
        try:
            future.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed to whoever asks for the result
            future.set_exception(exc)

    threading.Thread(target=call, name="harness-background", daemon=True).start()
    try:
        yield future
    finally:
        future.cancel()  # a call not yet started never starts


def _stage_name(name: str, replication: int) -> str:
    return name if replication == 0 else f"{name}_r{replication}"


# ---------------------------------------------------------------------------------------------
# Methods and experiments
# ---------------------------------------------------------------------------------------------
def _method_plan(suite: Suite, plugins: PluginManager) -> dict[str, Any]:
    """Resolve every learner name once (unknown names were already refused by validation)."""
    names = {m.learner for m in suite.methods} | {
        m.learner for exp in suite.experiments for m in (exp.methods or [])
    }
    return {name: plugins.get("learners", name).factory for name in names}


def _variants_of(factory, method_spec) -> list[str | None]:
    declared = learner_variants(factory)
    if method_spec.variants is None:
        return list(declared)
    bad = [v for v in method_spec.variants if v not in declared]
    if bad:
        raise BadInputError(
            f"learner {method_spec.learner!r} has no variant {bad[0]!r}; it has: "
            f"{', '.join(str(v) for v in declared)}"
        )
    return list(method_spec.variants)


def _run_experiment(exp, suite: Suite, table: pd.DataFrame, plugins, factories, runner, store, replication: int = 0,
                    executor=None):
    from harness.evaluation import MethodRun
    from harness.features import domain_adapt
    from harness.methods_stage import evaluate_experiment
    from harness.store import StoredTrajectories

    all_columns = [c for _, p in _feature_plugins(suite, plugins) for c in p.columns]
    columns = list(exp.columns or suite.features.columns or all_columns)
    splits = [exp.train] + ([exp.validation] if exp.validation else []) + [exp.test]
    frame = table[table["split"].isin(splits)].copy()
    frame, learner_columns = domain_adapt(frame, columns, exp.train, enabled=suite.features.domain_adaptation)

    def goal_table(split: str | None) -> GoalTable | None:
        if split is None:
            return None
        rows = frame[frame["split"] == split].reset_index(drop=True)
        # a reader that can travel: the fits may run in the executor's workers
        return GoalTable(rows, tuple(learner_columns), trajectory=StoredTrajectories(store.directory))

    methods = []
    for m in suite.methods_of(exp):
        factory = factories[m.learner]
        for variant in _variants_of(factory, m):
            grid = learner_grid(factory, variant)
            grid = {k: v for k, v in grid.items() if k not in m.params}  # a fixed parameter is not searched
            methods.append((factory, MethodRun(m.learner, variant, dict(m.params), grid)))
    fits = sum(1 + (math.prod(len(v) for v in run.grid.values()) if run.grid and exp.validation else 0)
               for _, run in methods)
    with StageProgress(f"methods ({exp.name})", total=fits, unit="fits") as progress, current_stage(progress):
        return evaluate_experiment(
            exp, methods, goal_table(exp.train), goal_table(exp.validation), goal_table(exp.test),
            runner, seed=suite.report.seed, goal_counts=exp.goal_counts, replication=replication,
            executor=_fit_executor(executor),
        )


def _fit_executor(executor):
    """Where the methods stage's fits run (issue 19 item 3): the run's executor when its workers
    can read this machine's cache (the nearest-neighbour baseline loads stored trajectories when it
    fits), else this process; ``serial`` runs them here as well."""
    if executor is None or executor.kind == "serial" or not executor.reads_driver_files:
        return None
    return executor


class _StoreRunner(BatchRunner):
    """Run the optimizer in test situations from given trajectories (nearest-neighbour baseline),
    through the store and the run's executor: a batch is one experience build."""

    def __init__(self, worlds, suite: Suite, opt_params, plugins, store, executor):
        from harness.experience import optimizer_identity

        self.by_id = {w.situation.situation_id: w for ws in worlds.values() for w in ws}
        self.suite, self.opt_params, self.plugins, self.store, self.executor = suite, opt_params, plugins, store, executor
        self.identity = optimizer_identity(plugins, suite.optimizer.plugin, opt_params)

    def run_many(self, requests):
        from harness.experience import build_experience, make_spec

        suite = self.suite
        specs = []
        for situation_id, init in requests:
            w = self.by_id[situation_id]
            init = np.asarray(init, dtype=float)
            # the goal nearest the trajectory's end seeds the goal configuration of the problem
            goal = min(w.goal_set.goals, key=lambda g: float(np.linalg.norm(np.asarray(g.q) - init[-1])))
            specs.append(make_spec(w.situation, goal, suite.task.goal_set.grasp_height, suite.optimizer.plugin,
                                   self.opt_params, self.plugins, init=init, identity=self.identity))
        rows, _ = build_experience(specs, self.store, self.executor, progress=False,
                                   timeout_s=suite.execution.timeout_s, retries=suite.execution.retries)
        return [{"cost": float(row.cost), "collision_free": bool(row.collision_free), "status": str(row.status),
                 "run_key": str(row.run_key),
                 "wall_s": float(row.wall_s)}  # evaluation records it as run_wall_s (issue 18)
                for row in rows.itertuples(index=False)]
