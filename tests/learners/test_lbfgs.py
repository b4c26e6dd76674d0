"""The neural net's hand-written gradient and L-BFGS against torch's autograd and torch.optim.LBFGS:
the same numbers bit for bit (the network trained before them is the reference)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from harness_plugins.learners._lbfgs import minimize
from harness_plugins.learners.neural_net import NeuralNet, _loss_and_gradient

from harness.checks import synthetic_goal_table


def _modules(d, h, seed):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        hidden = torch.nn.Linear(d, h, dtype=torch.float64)
        out = torch.nn.Linear(h, 1, dtype=torch.float64)
    return hidden, out


def _problem(n, d, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    X = torch.from_numpy(rng.standard_normal((n, d)))
    y = torch.from_numpy(scale * np.tanh(X.numpy() @ rng.standard_normal(d)) + 0.1 * rng.standard_normal(n))
    return X, y


def _autograd_loss(X, y, hidden, out, wd):
    pred = out(torch.tanh(hidden(X))).squeeze(1)
    return torch.mean((pred - y) ** 2) + wd * (hidden.weight.pow(2).sum() + out.weight.pow(2).sum())


def _torch_lbfgs(X, y, h, wd, max_iter, seed):
    """How the network was trained with torch.optim.LBFGS and autograd."""
    hidden, out = _modules(X.shape[1], h, seed)
    params = [*hidden.parameters(), *out.parameters()]
    optimizer = torch.optim.LBFGS(params, lr=1.0, max_iter=max_iter, history_size=20, tolerance_grad=1e-6,
                                  tolerance_change=1e-9, line_search_fn="strong_wolfe")

    def objective():
        optimizer.zero_grad()
        loss = _autograd_loss(X, y, hidden, out, wd)
        loss.backward()
        return loss

    optimizer.step(objective)
    loss = float(objective().detach())
    return [p.detach().clone() for p in params], loss, optimizer.state[params[0]]["func_evals"]


def _ours(X, y, h, wd, max_iter, seed):
    hidden, out = _modules(X.shape[1], h, seed)
    params = [p.detach().clone() for p in (hidden.weight, hidden.bias, out.weight, out.bias)]

    def objective():
        return _loss_and_gradient(X, y, *params, wd)

    evals = minimize(objective, params, lr=1.0, max_iter=max_iter, history_size=20, tolerance_grad=1e-6,
                     tolerance_change=1e-9)
    return params, objective()[0], evals


def _bits(tensors):
    return [t.numpy().tobytes() for t in tensors]


# shapes whose parameter blocks do and do not fill whole SIMD vectors, a single hidden unit, no decay
CASES = [(200, 8, 16, 1e-2, 100, 0), (150, 7, 5, 1e-1, 60, 3), (64, 3, 1, 0.0, 40, 1),
         (300, 11, 32, 1e-3, 100, 2), (40, 8, 8, 1e-2, 3, 4)]


@pytest.mark.parametrize("n,d,h,wd,max_iter,seed", CASES)
def test_gradient_is_autograd_bit_for_bit(n, d, h, wd, max_iter, seed):
    X, y = _problem(n, d, seed)
    hidden, out = _modules(d, h, seed)
    loss = _autograd_loss(X, y, hidden, out, wd)
    loss.backward()
    expected = torch.cat([p.grad.view(-1) for p in (hidden.weight, hidden.bias, out.weight, out.bias)])
    value, grad = _loss_and_gradient(X, y, *(p.detach() for p in (hidden.weight, hidden.bias, out.weight,
                                                                     out.bias)), wd)
    assert value == float(loss.detach())
    assert grad.numpy().tobytes() == expected.numpy().tobytes()


@pytest.mark.parametrize("n,d,h,wd,max_iter,seed", CASES)
def test_lbfgs_iterates_are_torch_lbfgs_bit_for_bit(n, d, h, wd, max_iter, seed):
    X, y = _problem(n, d, seed, scale=3.0)
    ref_params, ref_loss, ref_evals = _torch_lbfgs(X, y, h, wd, max_iter, seed)
    params, loss, evals = _ours(X, y, h, wd, max_iter, seed)
    assert evals == ref_evals
    assert loss == ref_loss
    assert _bits(params) == _bits(ref_params)


def test_already_optimal_start_stops_at_once():
    X, y = _problem(30, 4, 0)
    params = [torch.zeros(3, 4, dtype=torch.float64), torch.zeros(3, dtype=torch.float64),
              torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, dtype=torch.float64)]
    calls = []

    def flat():
        calls.append(1)
        return 0.0, torch.zeros(16, dtype=torch.float64)

    assert minimize(flat, params, max_iter=10) == 1 and len(calls) == 1


def test_neural_net_fit_is_the_autograd_network():
    table = synthetic_goal_table(12, seed=5)
    for kw in ({}, {"hidden_size": 8, "weight_decay": 1e-1}, {"variant": "data_efficient", "truncate_quantile": 0.5}):
        net = NeuralNet(**kw).fit(table)
        X, y = net._targets(table)
        Xt = torch.from_numpy(net.scaler_.transform(X).astype(np.float64))
        yt = torch.from_numpy((y - net.y_mean_) / net.y_scale_)
        (W1, b1, W2, b2), loss, _ = _torch_lbfgs(Xt, yt, net.hidden_size, net.weight_decay, net.max_iter,
                                                 net.random_state)
        assert net.W1_.tobytes() == W1.numpy().T.copy().tobytes()
        assert net.b1_.tobytes() == b1.numpy().tobytes()
        assert net.w2_.tobytes() == W2.numpy()[0].tobytes()
        assert net.b2_ == float(b2[0]) and net.loss_ == loss
