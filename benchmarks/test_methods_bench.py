"""Speed of the goal-set stage and of the methods stage's expensive parts (docs/design.md §8: the Fig. 9 main
experiment from a cold cache in 60 s; measured here, never asserted in tests).

* ``build_worlds`` for 48 situations of the Fig. 9 training split, in the driver and through a
  2-worker process executor (fig9_main builds 228);
* one neural-net and one GP fit on a Fig. 9-sized training table (~1,150 rows, 8 features);
* the neural net's data-efficient validation search (3 x 3 x 5 = 45 fits), as the pipeline runs it.

Run with ``python -m pytest benchmarks/test_methods_bench.py``.
"""

import pytest
from harness_plugins.learners.gaussian_process import GaussianProcess
from harness_plugins.learners.neural_net import NeuralNet

from harness.checks import synthetic_goal_table
from harness.evaluation import evaluate_method
from harness.executors import make_executor
from harness.suite import load_suite
from harness.worlds import build_worlds
from harness.world.robot import load_robot


@pytest.fixture(scope="module")
def fig9_train():
    suite = load_suite("scenarios/fig9_main.yaml")
    splits = {"train": suite.splits["train"].model_copy(update={"count": 48})}
    return suite.model_copy(update={"splits": {**suite.splits, **splits}}), load_robot("panda")


@pytest.fixture(scope="module")
def tables():
    train = synthetic_goal_table(130, n_features=8, noise=0.05, seed=1)
    validation = synthetic_goal_table(30, n_features=8, noise=0.05, seed=2, split="validation")
    test = synthetic_goal_table(30, n_features=8, noise=0.05, seed=3, split="test")
    return train, validation, test


def test_goal_sets_in_the_driver(benchmark, fig9_train):
    suite, robot = fig9_train
    benchmark.pedantic(build_worlds, args=(suite, robot, None, ["train"]), rounds=1, iterations=1)


def test_goal_sets_two_process_workers(benchmark, fig9_train):
    suite, robot = fig9_train

    def build():
        with make_executor("process", workers=2) as ex:  # worker start-up included, as in a run
            return build_worlds(suite, robot, None, ["train"], executor=ex)

    benchmark.pedantic(build, rounds=1, iterations=1)


def test_neural_net_fit(benchmark, tables):
    NeuralNet().fit(tables[0])  # torch's one-off set-up outside the timing
    benchmark(NeuralNet(hidden_size=16).fit, tables[0])


def test_gaussian_process_fit(benchmark, tables):
    benchmark.pedantic(GaussianProcess().fit, args=(tables[0],), rounds=3, iterations=1)


def test_neural_net_data_efficient_search(benchmark, tables):
    train, validation, test = tables
    grid = NeuralNet.hyperparameter_grid("data_efficient")
    benchmark.pedantic(evaluate_method, args=(NeuralNet, "neural_net", "data_efficient", {}, grid, train,
                                              validation, test, None, 0), rounds=1, iterations=1)
