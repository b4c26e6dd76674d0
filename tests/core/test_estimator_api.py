"""The plugin base classes keep scikit-learn's estimator API without importing scikit-learn
(harness.api.Estimator, issue 19 item 2): get_params, set_params, clone and repr give exactly what
sklearn.base.BaseEstimator gives for the same class, and every built-in plugin survives a clone."""

import pickle
import subprocess
import sys
import textwrap

import pytest
from sklearn.base import BaseEstimator, clone

from harness.api import Estimator, Learner, Optimizer
from harness.plugins import get_plugin_manager


class _Inner(Optimizer):
    def __init__(self, step=0.1, iterations=10):
        self.step = step
        self.iterations = iterations


class _Outer(Learner):
    def __init__(self, variant="vanilla", inner=None, C=1.0, grid=(1, 2)):
        self.variant = variant
        self.inner = inner
        self.C = C
        self.grid = grid


# The same classes on scikit-learn's own base: the reference.
class _InnerRef(BaseEstimator):
    __init__ = _Inner.__init__


class _OuterRef(BaseEstimator):
    __init__ = _Outer.__init__


def _pair(**outer):
    ours = _Outer(**{**outer, "inner": _Inner(step=0.5)})
    ref = _OuterRef(**{**outer, "inner": _InnerRef(step=0.5)})
    return ours, ref


def _plain(params: dict) -> dict:
    """Nested estimators replaced by their class-free parameters, so ours and the reference compare."""
    return {k: (v.get_params() if hasattr(v, "get_params") else v) for k, v in params.items()}


@pytest.mark.parametrize("deep", [False, True])
def test_get_params_is_sklearns(deep):
    ours, ref = _pair(C=3.0, variant="data_efficient")
    got, want = ours.get_params(deep=deep), ref.get_params(deep=deep)
    assert list(got) == list(want)  # same names, same (sorted) order: cache keys depend on it
    assert _plain(got) == _plain(want)


def test_set_params_is_sklearns_nested_and_refuses_unknown_names():
    ours, ref = _pair()
    assert ours.set_params(C=7.0, inner__iterations=3) is ours
    ref.set_params(C=7.0, inner__iterations=3)
    assert ours.C == 7.0 and ours.inner.iterations == 3
    assert _plain(ours.get_params()) == _plain(ref.get_params())
    with pytest.raises(ValueError, match="Invalid parameter 'Cee'") as ours_err:
        ours.set_params(Cee=1.0)
    with pytest.raises(ValueError) as ref_err:
        ref.set_params(Cee=1.0)
    assert str(ours_err.value).split(" for estimator")[0] == str(ref_err.value).split(" for estimator")[0]


def test_clone_is_sklearns():
    ours, _ = _pair(C=2.0)
    ours.fitted_ = 1
    twin = clone(ours)
    assert type(twin) is _Outer and twin is not ours and not hasattr(twin, "fitted_")
    assert twin.inner is not ours.inner and twin.inner.get_params() == ours.inner.get_params()
    assert twin.get_params(deep=False).keys() == ours.get_params(deep=False).keys()

    class Modifies(Learner):
        def __init__(self, C=1.0):
            self.C = float(C) * 2  # sklearn's sanity check must still catch this

    with pytest.raises(RuntimeError, match="modifies parameter C"):
        clone(Modifies(C=1.0))


def test_repr_is_sklearns():
    assert repr(_Inner()) == "_Inner()"
    assert repr(_Inner(step=0.5)) == repr(_InnerRef(step=0.5)).replace("_InnerRef", "_Inner")
    assert repr(_Outer(C=2.0)) == "_Outer(C=2.0)"


def test_state_is_the_objects_own_and_it_pickles():
    ours = _Inner(step=0.25)
    assert not isinstance(ours, BaseEstimator) and isinstance(ours, Estimator)
    back = pickle.loads(pickle.dumps(ours))
    assert type(back) is _Inner and back.__dict__ == {"step": 0.25, "iterations": 10}


def test_every_builtin_plugin_clones_and_round_trips():
    pm = get_plugin_manager(lazy=False)
    for kind in ("optimizers", "features", "learners"):
        for name in pm.names(kind):
            est = pm.create(kind, name)
            params = est.get_params(deep=False)
            twin = clone(est)
            assert type(twin) is type(est) and twin.get_params(deep=False) == params, (kind, name)
            assert est.set_params(**params) is est and est.get_params(deep=False) == params, (kind, name)


def test_the_drivers_parameter_read_is_sklearns_get_params():
    """harness.api.optimizer_params keys every run on its optimizer's parameters without importing
    scikit-learn (_init_params): the same names, order and values as BaseEstimator.get_params for
    every built-in plugin (defaults and given values), for the classes above, and a *args refused."""
    from harness.api import _init_params, optimizer_params

    pm = get_plugin_manager(lazy=False)
    for kind in ("optimizers", "features", "learners"):
        for name in pm.names(kind):
            est = pm.create(kind, name)
            want = est.get_params(deep=False)
            assert list(_init_params(est).items()) == list(want.items()), (kind, name)
    chomp = pm.create("optimizers", "goalset_chomp", max_iterations=7)
    assert optimizer_params(chomp, {"max_iterations": 7}) == chomp.get_params(deep=False)
    assert optimizer_params(chomp, {})["max_iterations"] == 7
    ours, ref = _pair(C=3.0)
    assert list(_init_params(ours)) == list(ref.get_params(deep=False))
    assert _plain(_init_params(ours)) == _plain(ref.get_params(deep=False))

    class Star(Optimizer):
        def __init__(self, *args, step=0.1):
            self.step = step

    with pytest.raises(RuntimeError):
        _init_params(Star())
    with pytest.raises(RuntimeError):
        type("StarRef", (BaseEstimator,), {"__init__": Star.__init__})._get_param_names()  # sklearn's own refusal


def test_an_optimizers_own_get_params_is_what_keys_its_runs():
    from harness.api import optimizer_params

    class Custom(Optimizer):
        def __init__(self, step=0.1):
            self.step = step

        def get_params(self, deep=True):
            return {"step": self.step, "extra": "own"}

    assert optimizer_params(Custom(step=0.2), {}) == {"step": 0.2, "extra": "own"}


def test_a_run_keys_its_specs_without_importing_scikit_learn():
    from tests.helpers import REPO

    code = textwrap.dedent("""
        import sys
        from harness.experience import optimizer_identity
        from harness.plugins import get_plugin_manager
        identity = optimizer_identity(get_plugin_manager(lazy=True), "goalset_chomp", {"max_iterations": 50})
        print(identity.params["max_iterations"], "sklearn" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=300, check=True)
    assert out.stdout.split() == ["50", "False"]


def test_the_fits_a_methods_stage_shares_are_found_without_importing_scikit_learn():
    """The driver asks every grid point's learner for its fit signature before the first fit goes
    out (harness.methods_stage._share_fits): that read must not cost the waiting workers an import."""
    from tests.helpers import REPO

    code = textwrap.dedent("""
        import itertools, sys
        from harness.api import learner_fit_signature, learner_variants
        from harness.plugins import get_plugin_manager
        pm = get_plugin_manager(lazy=True)
        signatures = set()
        for name in ("svm", "ioc", "linear_regression", "gaussian_process", "neural_net", "ranking"):
            factory = pm.get("learners", name).factory
            for variant in learner_variants(factory):
                grid = factory.hyperparameter_grid(variant)
                for values in itertools.product(*grid.values()):
                    signatures.add(learner_fit_signature(factory(variant=variant, **dict(zip(grid, values)))))
        print(len(signatures), "sklearn" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=300, check=True)
    count, imported = out.stdout.split()
    assert int(count) > 20 and imported == "False"
