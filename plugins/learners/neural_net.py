"""One-hidden-layer neural network regression of the final cost (paper §3.2.3), in torch."""

from __future__ import annotations

import contextlib
import sys

import numpy as np
from harness_plugins.learners._common import CostRegressor, fit_scaler, standardise

from harness import hookimpl
from harness.api import GoalTable

HIDDEN_SIZES = [8, 16, 32]
WEIGHT_DECAYS = [1e-3, 1e-2, 1e-1]
TRUNCATE_QUANTILES = [0.3, 0.5, 0.7, 0.9, 1.0]


def _flat_parameters(tensors):
    """Leaf copies of ``tensors`` that are views of one flat vector, with gradients in one flat buffer.

    Returns the views and the flat vector, whose ``grad`` is the buffer: torch's L-BFGS then works on
    a single tensor, and a backward pass (gradients accumulate in place into an existing ``grad``)
    fills the buffer through the views, in the order ``torch.cat`` of the four would give.
    """
    import torch

    flat = torch.cat([t.detach().reshape(-1) for t in tensors])
    flat.grad = torch.zeros_like(flat)
    sizes = [t.numel() for t in tensors]
    views = []
    for t, value, grad in zip(tensors, flat.split(sizes), flat.grad.split(sizes)):
        view = value.view_as(t).requires_grad_()
        view.grad = grad.view_as(t)
        views.append(view)
    return (*views, flat)


# where torch._disable_dynamo caches the disabled version of a function (torch/_compile.py)
_DYNAMO_DISABLE = "__dynamo_disable"


@contextlib.contextmanager
def _dynamo_left_unimported():
    """Build a torch optimizer without importing ``torch._dynamo`` (~1 s and ~100 MB per process).

    ``Optimizer.__init__`` calls ``add_param_group``, which torch wraps in ``torch._disable_dynamo``:
    its first call imports the compiler stack only to mark the method as one torch.compile must
    not trace. Nothing here is compiled, so inside this block the method's cached "disabled"
    version (the ``__dynamo_disable`` attribute that wrapper looks up on the plain function) is
    the plain function itself; on exit that entry is removed again, so the caller's process is
    left as it was. A torch whose wrapper looks different, or a process that has imported
    ``torch._dynamo`` already, is left alone.
    """
    import torch

    plain = getattr(torch.optim.Optimizer.add_param_group, "__wrapped__", None)
    seeded = (plain is not None and "torch._dynamo" not in sys.modules
              and getattr(plain, _DYNAMO_DISABLE, None) is None)
    if seeded:
        setattr(plain, _DYNAMO_DISABLE, plain)
    try:
        yield
    finally:
        if seeded and getattr(plain, _DYNAMO_DISABLE, None) is plain:
            delattr(plain, _DYNAMO_DISABLE)


def _set_deterministic(mode: bool, warn_only: bool) -> None:
    """``torch.use_deterministic_algorithms(mode, warn_only=warn_only)`` for eager code.

    The public function also sets ``torch._inductor.config.deterministic``, and importing that
    config imports the compiler stack (``torch._inductor``, ``torch._dynamo``: ~1 s per process).
    Nothing here is compiled, so while no one has imported that config, only the flag eager
    operators read is set (the one the public function sets, through the same call); once
    someone has, the public function keeps both in step.
    """
    import torch

    setter = getattr(torch._C, "_set_deterministic_algorithms", None)
    if setter is None or "torch._inductor.config" in sys.modules:
        torch.use_deterministic_algorithms(mode, warn_only=warn_only)
    else:
        setter(mode, warn_only=warn_only)


class NeuralNet(CostRegressor):
    """``U(g) ≈ w₂ᵀ tanh(W₁ f_g + b₁) + b₂``, the paper's back-propagation network with one hidden layer.

    Features and targets are standardised with training statistics. The loss is the mean squared
    error plus ``weight_decay · (‖W₁‖² + ‖w₂‖²)`` (biases are not decayed), minimised full-batch with
    L-BFGS in float64 on one thread, with ``torch.manual_seed(random_state)`` and deterministic
    algorithms, so a refit gives bit-identical predictions. The hidden size and the weight decay are
    validated for both variants, as in the paper.

    Validation search (the core's, harness/evaluation.py): vanilla searches ``hidden_size`` ×
    ``weight_decay`` (:data:`HIDDEN_SIZES`, :data:`WEIGHT_DECAYS`) by the validation loss over min
    (``loss_over_min``); data-efficient searches those and ``truncate_quantile``
    (:data:`TRUNCATE_QUANTILES`) jointly by the fit error on the low- and medium-cost validation
    examples (``low_cost_fit_error``, paper Fig. 6 right), as every truncating regressor does.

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
        import torch  # here, not at the top: a suite without the neural net never loads torch

        Xt = torch.from_numpy(standardise(self.scaler_, X))
        yt = torch.from_numpy((y - self.y_mean_) / self.y_scale_)

        threads = torch.get_num_threads()
        deterministic = torch.are_deterministic_algorithms_enabled()
        warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
        try:
            # Global torch settings are restored afterwards: a learner must not change its caller's.
            torch.set_num_threads(1)
            _set_deterministic(True, warn_only=False)
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(self.random_state)
                hidden = torch.nn.Linear(X.shape[1], int(self.hidden_size), dtype=torch.float64)
                out = torch.nn.Linear(int(self.hidden_size), 1, dtype=torch.float64)
            W1, b1, W2, b2, flat = _flat_parameters([hidden.weight, hidden.bias, out.weight, out.bias])
            # One flat parameter in the order torch's L-BFGS would concatenate the four: the same
            # vectors, gradients and steps, without its per-tensor bookkeeping on every evaluation.
            with _dynamo_left_unimported():
                optimizer = torch.optim.LBFGS(
                    [flat], lr=1.0, max_iter=int(self.max_iter), history_size=20,
                    tolerance_grad=1e-6, tolerance_change=1e-9, line_search_fn="strong_wolfe",
                )
            weight_decay = self.weight_decay

            def loss_of() -> torch.Tensor:
                pred = torch.nn.functional.linear(torch.tanh(torch.nn.functional.linear(Xt, W1, b1)), W2, b2)
                return torch.mean((pred.squeeze(1) - yt) ** 2) + weight_decay * (W1.pow(2).sum() + W2.pow(2).sum())

            def objective() -> torch.Tensor:
                flat.grad.zero_()  # backward accumulates into the views of this buffer
                loss = loss_of()
                loss.backward()
                return loss

            optimizer.step(objective)
            with torch.no_grad():  # the final objective's value; its gradient is not needed
                self.loss_ = float(loss_of())
        finally:
            torch.set_num_threads(threads)
            _set_deterministic(deterministic, warn_only=warn_only)

        self.W1_ = W1.detach().numpy().T.copy()
        self.b1_ = b1.detach().numpy().copy()
        self.w2_ = W2.detach().numpy()[0].copy()
        self.b2_ = float(b2.detach().numpy()[0])
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        X = self._features(table)
        Z = standardise(self.scaler_, X)
        pred = np.tanh(Z @ self.W1_ + self.b1_) @ self.w2_ + self.b2_
        return pred * self.y_scale_ + self.y_mean_


@hookimpl
def harness_register_learners(register):
    register("neural_net", NeuralNet)
