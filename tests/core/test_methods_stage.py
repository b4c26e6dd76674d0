"""The methods stage through an executor (issue 19 item 3): one task per (method, grid point),
the same results whatever the executor, the worker count or the order tasks finish in."""

from __future__ import annotations

import numpy as np
import pytest

from harness.evaluation import MethodRun
from harness.executors import ProcessExecutor
from harness.methods_stage import FitTask, evaluate_experiment, run_fit_task
from harness.plugins import get_plugin_manager
from tests.experience.dask_cluster import needs_dask
from tests.helpers import METHODS, goal_table, synthetic_runner


class _Experiment:
    name, similarity, goal_counts = "main", None, (1, 2, 4, 8)


def _tables():
    return (goal_table("train", 12, 1), goal_table("validation", 6, 2),
            goal_table("test", 8, 3, fail_some=True))


def _methods():
    """The report tests' fakes (a trajectory-choosing one among them) and real built-in learners
    with their grids, so a wave of tasks holds many grid points of different cost."""
    registry = get_plugin_manager()
    out = list(METHODS)
    for name, variant in (("svm", "data_efficient"), ("linear_regression", "data_efficient"),
                          ("ioc", "vanilla"), ("oracle", None), ("random", None)):
        factory = registry.get("learners", name).factory
        from harness.api import learner_grid

        out.append((factory, MethodRun(name, variant, {}, learner_grid(factory, variant))))
    # a broken method: its fits raise in whichever process runs them
    svm = registry.get("learners", "svm").factory
    out.append((svm, MethodRun("svm", "vanilla", {"C": "not a number"}, {})))
    return out


def _comparable(result):
    """Everything a run reports except timings."""
    out = []
    for m in result.methods:
        choices = m.choices.drop(columns=["choose_ms"]).reset_index(drop=True)
        curve = [dict(e) for e in m.validation_curve]
        out.append((m.method, m.variant, m.hyperparameters, curve, choices.to_dict("list"), m.error,
                    None if m.predictions is None else m.predictions.to_dict("list"), m.sees_test_outcomes))
    return out, result.goal_count_curve.to_dict("list"), result.notes


@pytest.fixture(scope="module")
def in_process():
    train, validation, test = _tables()
    return evaluate_experiment(_Experiment, _methods(), train, validation, test, synthetic_runner, seed=5)


@pytest.mark.parametrize("kind", ["process", pytest.param("dask", marks=needs_dask)])
def test_fits_through_two_workers_give_the_same_results_as_in_process(in_process, kind):
    """Through two process workers or a dask LocalCluster of two (the refits streaming behind the
    grids in both), the same curves, choices and predictions as in this process."""
    from harness.executors import make_executor

    train, validation, test = _tables()
    with make_executor(kind, workers=2) as ex:
        pooled = evaluate_experiment(_Experiment, _methods(), train, validation, test, synthetic_runner, seed=5,
                                     executor=ex)
    assert _comparable(pooled) == _comparable(in_process)
    searched = [m for m in pooled.methods if len(m.validation_curve) > 1]
    assert len(searched) >= 3  # the grids really were searched, one task per point
    assert [e["params"] for e in searched[0].validation_curve] == \
        [e["params"] for e in in_process.methods[[x.label for x in in_process.methods].index(searched[0].label)]
         .validation_curve]


def test_a_broken_method_is_one_failed_row_and_the_others_keep_theirs(in_process):
    broken = [m for m in in_process.methods if m.error is not None]
    assert [(m.method, m.variant) for m in broken] == [("svm", "vanilla")]
    assert broken[0].choices.empty and broken[0].hyperparameters == {}
    assert any("svm (vanilla): failed" in n for n in in_process.notes)
    assert all(len(m.choices) == 8 for m in in_process.methods if m.error is None)
    # the trajectory-choosing method was scored by the driver's runner
    nn = next(m for m in in_process.methods if m.method == "nearest_neighbour")
    assert set(nn.choices["run_key"]) >= {"nn:test/1"}


def test_a_methods_trajectory_choices_are_run_in_one_batch(in_process):
    """A batching runner (the pipeline's) gets every test situation of the trajectory-choosing
    method in one call, so the run's executor can spread the runs over its workers, and the scores
    are those of one run per call."""
    from harness.evaluation import BatchRunner

    class Counting(BatchRunner):
        def __init__(self):
            self.batches = []

        def run_many(self, requests):
            self.batches.append([sid for sid, _ in requests])
            return [synthetic_runner(sid, init) for sid, init in requests]

    runner = Counting()
    train, validation, test = _tables()
    batched = evaluate_experiment(_Experiment, _methods(), train, validation, test, runner, seed=5)
    assert _comparable(batched) == _comparable(in_process)
    nn = next(m for m in in_process.methods if m.method == "nearest_neighbour")
    scored = nn.choices.loc[~nn.choices["excluded"].astype(bool), "situation_id"].tolist()
    assert len(scored) >= 2 and runner.batches == [scored]


def test_the_order_tasks_finish_in_does_not_matter(in_process):
    """Outcomes arriving in reverse order of submission give the same curves and choices (the
    refits, put into the feed as their grids come back, too)."""
    train, validation, test = _tables()

    class Reversed:
        kind, workers, reads_driver_files = "reversed", 1, True

        def run(self, fn, items, **_):
            source = iter(items)
            while batch := list(source):  # all there is now; a Feed may hold more after these outcomes
                for item in reversed(batch):
                    yield item, fn(item)

    shuffled = evaluate_experiment(_Experiment, _methods(), train, validation, test, synthetic_runner, seed=5,
                                   executor=Reversed())
    assert _comparable(shuffled) == _comparable(in_process)


def test_a_task_reports_a_learner_exception_instead_of_raising():
    from tests.helpers import LinearCost

    train = _tables()[0]
    task = FitTask(0, None, LinearCost, "linear_regression", "vanilla", {"truncate": "x"}, {}, train, (), seed=0)
    outcome = run_fit_task(task)
    assert outcome.error is not None and outcome.error.startswith(("TypeError", "ValueError", "UFuncTypeError"))
    assert "while fitting linear_regression (vanilla)" in outcome.trace  # the note _fit adds
    assert isinstance(outcome.exception, Exception)  # evaluate_method re-raises it


def test_stored_trajectories_travel_to_a_worker_and_read_the_drivers_cache(tmp_path):
    """The nearest-neighbour baseline's fit loads stored trajectories: the table's reader must
    pickle and find the same run in another process."""
    import pickle

    import numpy as np

    from harness.store import Store, StoredTrajectories
    from tests.helpers import key, make_row

    traj = np.arange(14.0).reshape(2, 7)
    with Store.open(tmp_path) as store:
        store.commit(make_row(key(1)), traj)
    reader = pickle.loads(pickle.dumps(StoredTrajectories(tmp_path)))
    with ProcessExecutor(workers=1) as ex:
        [(_, loaded)] = list(ex.run(reader, [key(1)]))
    np.testing.assert_array_equal(loaded, traj)


def test_the_fits_use_the_runs_executor_unless_its_workers_cannot_read_the_cache():
    from harness.executors import SerialExecutor
    from harness.pipeline import _fit_executor

    class Remote:  # a dask scheduler address: workers anywhere
        kind, workers, reads_driver_files = "dask", 8, False

    with ProcessExecutor(workers=1) as ex:
        assert _fit_executor(ex) is ex
    assert _fit_executor(SerialExecutor()) is None
    assert _fit_executor(Remote()) is None
    assert _fit_executor(None) is None


def _load_parcel(blob: bytes):
    """In a worker: unpickle a parcel twice and read it (module-level, so it travels)."""
    import os
    import pickle

    first = pickle.loads(blob).get()
    os.remove(pickle.loads(blob).path)  # the second read must come from the process's own copy
    return len(first.frame), first.frame.equals(pickle.loads(blob).get().frame)


def test_a_tasks_tables_travel_once_per_worker_not_with_every_task(tmp_path):
    """What every task of an experiment carries (its train table, its offered situations) goes to
    a worker by reference: a task pickles to a few hundred bytes whatever the table's size, and a
    worker reads the table's file once and keeps it."""
    import pickle

    from harness.methods_stage import Parcel

    big = goal_table("train", 200, 1)
    parcel = Parcel(big, str(tmp_path))
    blob = pickle.dumps(parcel)
    assert len(blob) < 500 < len(pickle.dumps(big))  # the table is in the file, not the message
    assert parcel.get() is big                            # in the driver: the value itself
    with ProcessExecutor(workers=1) as ex:
        [(_, (rows, same))] = list(ex.run(_load_parcel, [blob]))
    assert rows == len(big.frame) and same


def test_a_fit_two_grid_points_declare_alike_is_fitted_once_with_the_same_results(monkeypatch):
    """The neural net's vanilla grid point (h, wd) and its data-efficient one (h, wd, q = 1) are one
    fit (``fit_signature``): the validation search fits it once, and every curve, choice and
    prediction is what a fit per grid point gives."""
    import harness.methods_stage as stage
    from harness.api import learner_grid

    net = get_plugin_manager().get("learners", "neural_net").factory
    fits: list[tuple] = []

    def counted(**params):
        learner = net(**params)
        real_fit = learner.fit

        def fit(table):
            fits.append(learner.fit_signature())
            return real_fit(table)

        learner.fit = fit
        return learner

    counted.variants, counted.validation_criterion = net.variants, net.validation_criterion
    counted.fit_signature = net.fit_signature  # the factory declares its fits' signatures
    grid = {"hidden_size": [4, 8], "weight_decay": [1e-2]}
    methods = [(counted, MethodRun("neural_net", "vanilla", {"max_iter": 20}, grid)),
               (counted, MethodRun("neural_net", "data_efficient", {"max_iter": 20},
                                   {**grid, "truncate_quantile": [0.5, 1.0]}))]
    train, validation, test = _tables()
    shared = evaluate_experiment(_Experiment, methods, train, validation, test, synthetic_runner, seed=5)
    shared_fits = list(fits)
    fits.clear()
    monkeypatch.setattr(stage, "learner_fit_signature", lambda learner: None)  # a fit per grid point
    separate = evaluate_experiment(_Experiment, methods, train, validation, test, synthetic_runner, seed=5)
    assert _comparable(shared) == _comparable(separate)
    # 2 + 4 grid points and 2 final fits; the two vanilla points ride on their q = 1 twins
    assert len(fits) == 8 and len(shared_fits) == 6
    assert sorted(map(repr, set(shared_fits))) == sorted(map(repr, set(fits)))
    de = next(m for m in shared.methods if m.variant == "data_efficient")
    assert [e["params"]["truncate_quantile"] for e in de.validation_curve] == [0.5, 1.0, 0.5, 1.0]
    # the data-efficient points are ranked by their fit error, which the shared fit computed
    assert {e["criterion"] for e in de.validation_curve} == {"low_cost_fit_error"}
    assert all(np.isfinite(e["criterion_value"]) for e in de.validation_curve)
    assert learner_grid(net, "data_efficient")["truncate_quantile"][-1] == 1.0  # the shipped grid has the twin


def test_a_refit_runs_as_soon_as_its_own_grid_is_back(monkeypatch):
    """No barrier between the waves: a searched method's refit is taken next once its last grid
    point is back, before the grid points of the methods after it (which used to wait for every
    method's grid), and each method is scored as soon as its final fit is back."""
    import harness.methods_stage as stage

    ran, scored = [], []
    real, real_result = stage.run_fit_task, stage._method_result

    def recording(task):
        ran.append((task.method_index, task.combo_index))
        return real(task)

    def scoring(m, *args):
        scored.append((m.index, len(ran)))
        return real_result(m, *args)

    monkeypatch.setattr(stage, "run_fit_task", recording)
    monkeypatch.setattr(stage, "_method_result", scoring)
    train, validation, test = _tables()
    evaluate_experiment(_Experiment, _methods(), train, validation, test, synthetic_runner, seed=5)
    # a method's test choices are scored as its final fit comes back, while other fits are still
    # to run (not all after the last), except those that need optimizer runs (nearest_neighbour)
    assert dict(scored)[0] == 1 and sorted(m for m, _ in scored) == list(range(len(_methods())))
    assert dict(scored)[4] == len(ran)
    first = 1  # METHODS[1], the first method with a grid
    grid = [k for k, (method, combo) in enumerate(ran) if method == first and combo is not None]
    refit = ran.index((first, None))
    assert len(grid) == 4 and refit == grid[-1] + 1
    later = [k for k, (method, combo) in enumerate(ran) if method > first and combo is not None]
    assert later and refit < later[0]


def test_a_search_of_trajectory_choices_is_scored_after_the_stream():
    """A grid point that chooses trajectories needs optimizer runs to be scored, and the runner
    runs them through the executor that is streaming the fits: that method is scored, and
    refitted, once the stream is over, and so are test choices that are trajectories (an executor
    is never re-entered); the other methods' test choices are scored while the stream runs."""
    from harness.evaluation import BatchRunner
    from tests.helpers import ReuseTrajectory

    class SearchedReuse(ReuseTrajectory):
        def __init__(self, variant=None, depth=1):
            self.variant, self.depth = variant, depth

        @classmethod
        def hyperparameter_grid(cls, variant):
            return {"depth": [1, 2]}

    class NotReentrant:
        kind, workers, reads_driver_files = "not-reentrant", 1, True
        streaming = False

        def run(self, fn, items, **_):
            assert not NotReentrant.streaming, "the executor was re-entered"
            NotReentrant.streaming = True
            try:
                for item in items:
                    yield item, fn(item)
            finally:
                NotReentrant.streaming = False

    executor = NotReentrant()

    class ThroughExecutor(BatchRunner):
        def run_many(self, requests):
            return [synthetic_runner(sid, init) for (sid, init), _ in executor.run(lambda r: r, requests)]

    train, validation, test = _tables()
    methods = [(SearchedReuse, MethodRun("reuse", None, {}, SearchedReuse.hyperparameter_grid(None))), METHODS[1],
               (ReuseTrajectory, MethodRun("nearest_neighbour"))]  # no search: its test choices need runs too
    result = evaluate_experiment(_Experiment, methods, train, validation, test, ThroughExecutor(), seed=5,
                                 executor=executor)
    assert [m.error for m in result.methods] == [None, None, None]
    assert set(result.methods[2].choices["run_key"]) >= {"nn:test/1"}
    reuse = result.methods[0]
    assert [e["params"] for e in reuse.validation_curve] == [{"depth": 1}, {"depth": 2}]
    assert all(np.isfinite(e["loss_over_min_pct"]) for e in reuse.validation_curve)
    assert reuse.hyperparameters == {"depth": 1} and len(reuse.choices) == 8
