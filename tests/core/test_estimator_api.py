"""The plugin base classes keep scikit-learn's estimator API without importing scikit-learn
(harness.api.Estimator, issue 19 item 2): get_params, set_params, clone and repr give exactly what
sklearn.base.BaseEstimator gives for the same class, and every built-in plugin survives a clone."""

import pickle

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
