"""One-hidden-layer neural network regression of the final cost (paper §3.2.3), in torch."""

from __future__ import annotations

import numpy as np
import torch
from harness_plugins.learners._common import CostRegressor, fit_scaler
from harness_plugins.learners._lbfgs import minimize

from harness import hookimpl
from harness.api import GoalTable

HIDDEN_SIZES = [8, 16, 32]
WEIGHT_DECAYS = [1e-3, 1e-2, 1e-1]
TRUNCATE_QUANTILES = [0.3, 0.5, 0.7, 0.9, 1.0]


@torch.no_grad()
def _loss_and_gradient(X: torch.Tensor, y: torch.Tensor, W1: torch.Tensor, b1: torch.Tensor, W2: torch.Tensor,
                       b2: torch.Tensor, weight_decay: float) -> tuple[float, torch.Tensor]:
    """The training objective and its gradient (flat, in the order W1, b1, W2, b2).

    The forward pass is ``torch.nn.Linear``'s (``addmm``), and the backward pass is written out
    as the very operations autograd runs for it (``mean``/``pow`` backward, ``addmm``'s ``mm``
    backward for the layouts here, ``tanh_backward``, the broadcast bias reduced with
    ``sum(0, keepdim=True)``), so values and gradients are bit for bit autograd's
    (``tests/learners/test_lbfgs.py``), without building a graph at every evaluation.
    """
    h = torch.tanh(torch.addmm(b1, X, W1.t()))
    r = torch.addmm(b2, h, W2.t()).squeeze(1) - y
    loss = torch.mean(r ** 2) + weight_decay * (W1.pow(2).sum() + W2.pow(2).sum())
    g_out = ((2.0 * r) * (1.0 / X.shape[0])).unsqueeze(1)            # d loss / d output, (N, 1)
    g_pre = torch.ops.aten.tanh_backward(g_out.mm(W2), h)            # d loss / d hidden pre-activation
    grad = torch.cat([
        (g_pre.t().mm(X) + (2.0 * W1) * weight_decay).view(-1),
        g_pre.sum([0], keepdim=True).view(-1),
        (g_out.t().mm(h) + (2.0 * W2) * weight_decay).view(-1),
        g_out.sum([0], keepdim=True).view(-1),
    ])
    return float(loss), grad


class NeuralNet(CostRegressor):
    """``U(g) ≈ w₂ᵀ tanh(W₁ f_g + b₁) + b₂``, the paper's back-propagation network with one hidden layer.

    Features and targets are standardised with training statistics. The loss is the mean squared
    error plus ``weight_decay · (‖W₁‖² + ‖w₂‖²)`` (biases are not decayed), minimised full-batch with
    L-BFGS (strong-Wolfe line search, history 20) in float64 on one thread, from
    ``torch.nn.Linear``'s initialisation under ``torch.manual_seed(random_state)``, so a refit gives
    bit-identical predictions. The gradient is written out and the L-BFGS is
    :func:`~harness_plugins.learners._lbfgs.minimize`: the iterates of ``torch.optim.LBFGS`` with
    autograd, bit for bit, for about a third less time per fit (and without the ~1 s import of
    ``torch._dynamo`` that the first ``torch.optim`` optimizer, or ``use_deterministic_algorithms``,
    costs a process). Every operation here is deterministic on the CPU. The hidden size and the
    weight decay are validated for both variants, as in the paper.

    Parameters
    ----------
    variant : {"vanilla", "data_efficient"}
        ``data_efficient`` clips the training costs at ``truncate_quantile`` (§3.2.3b).
    hidden_size : int
        Units in the hidden layer.
    weight_decay : float
        L2 penalty coefficient on the weights.
    truncate_quantile : float in (0, 1] or None
        Data-efficient variant only; ``None`` uses 0.7.
    max_iter : int
        L-BFGS iterations.
    random_state : int
        Seed of the weight initialisation.

    Attributes
    ----------
    W1_ (d, h), b1_ (h,), w2_ (h,), b2_ : the trained weights as numpy arrays
    scaler_, y_mean_, y_scale_ : feature and target standardisation
    threshold_ : float
    loss_ : float
        Final training objective (standardised units).
    """

    def __init__(
        self,
        variant: str = "vanilla",
        hidden_size: int = 16,
        weight_decay: float = 1e-2,
        truncate_quantile: float | None = None,
        max_iter: int = 100,
        random_state: int = 0,
    ):
        self.variant = variant
        self.hidden_size = hidden_size
        self.weight_decay = weight_decay
        self.truncate_quantile = truncate_quantile
        self.max_iter = max_iter
        self.random_state = random_state

    @classmethod
    def hyperparameter_grid(cls, variant):
        grid = {"hidden_size": list(HIDDEN_SIZES), "weight_decay": list(WEIGHT_DECAYS)}
        if variant == "data_efficient":
            grid["truncate_quantile"] = list(TRUNCATE_QUANTILES)
        return grid

    def fit(self, table: GoalTable) -> NeuralNet:
        X, y = self._targets(table)
        self.scaler_ = fit_scaler(X)
        self.y_mean_ = float(y.mean())
        self.y_scale_ = float(y.std()) or 1.0
        Xt = torch.from_numpy(self.scaler_.transform(X).astype(np.float64))
        yt = torch.from_numpy((y - self.y_mean_) / self.y_scale_)

        threads = torch.get_num_threads()
        try:
            # Global torch settings are restored afterwards: a learner must not change its caller's.
            torch.set_num_threads(1)
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(self.random_state)
                hidden = torch.nn.Linear(X.shape[1], int(self.hidden_size), dtype=torch.float64)
                out = torch.nn.Linear(int(self.hidden_size), 1, dtype=torch.float64)
            params = [p.detach().clone() for p in (hidden.weight, hidden.bias, out.weight, out.bias)]

            def objective() -> tuple[float, torch.Tensor]:
                return _loss_and_gradient(Xt, yt, *params, self.weight_decay)

            minimize(objective, params, lr=1.0, max_iter=int(self.max_iter), history_size=20,
                     tolerance_grad=1e-6, tolerance_change=1e-9)
            self.loss_ = objective()[0]
        finally:
            torch.set_num_threads(threads)

        W1, b1, w2, b2 = params
        self.W1_ = W1.numpy().T.copy()
        self.b1_ = b1.numpy().copy()
        self.w2_ = w2.numpy()[0].copy()
        self.b2_ = float(b2.numpy()[0])
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        X = self._features(table)
        # StandardScaler.transform's arithmetic (subtract, then divide) without its ~0.1 ms of input checks
        Z = (X - self.scaler_.mean_) / self.scaler_.scale_
        pred = np.tanh(Z @ self.W1_ + self.b1_) @ self.w2_ + self.b2_
        return pred * self.y_scale_ + self.y_mean_


@hookimpl
def harness_register_learners(register):
    register("neural_net", NeuralNet)
