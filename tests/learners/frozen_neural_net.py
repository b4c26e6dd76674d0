"""The neural net's fit as of commit dc21e00 (four torch parameters, ``optimizer.zero_grad``, a final
objective with backward), kept verbatim as the reference the restructured fit must equal bit for bit."""

from __future__ import annotations

import numpy as np
from harness_plugins.learners._common import fit_scaler
from harness_plugins.learners.neural_net import NeuralNet

from harness.api import GoalTable


class FrozenNeuralNet(NeuralNet):
    """:class:`NeuralNet` with the dc21e00 ``fit`` (and the dc21e00 feature matrix, ``table.X``)."""

    def _checked_X(self, table: GoalTable) -> np.ndarray:
        return table.X

    def fit(self, table: GoalTable) -> FrozenNeuralNet:
        X, y = self._targets(table)
        self.scaler_ = fit_scaler(X)
        self.y_mean_ = float(y.mean())
        self.y_scale_ = float(y.std()) or 1.0
        import torch  # here, not at the top: a suite without the neural net never loads torch

        Xt = torch.from_numpy(self.scaler_.transform(X).astype(np.float64))
        yt = torch.from_numpy((y - self.y_mean_) / self.y_scale_)

        threads = torch.get_num_threads()
        deterministic = torch.are_deterministic_algorithms_enabled()
        try:
            # Global torch settings are restored afterwards: a learner must not change its caller's.
            torch.set_num_threads(1)
            torch.use_deterministic_algorithms(True)
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(self.random_state)
                hidden = torch.nn.Linear(X.shape[1], int(self.hidden_size), dtype=torch.float64)
                out = torch.nn.Linear(int(self.hidden_size), 1, dtype=torch.float64)
            params = [*hidden.parameters(), *out.parameters()]
            optimizer = torch.optim.LBFGS(
                params, lr=1.0, max_iter=int(self.max_iter), history_size=20,
                tolerance_grad=1e-6, tolerance_change=1e-9, line_search_fn="strong_wolfe",
            )

            def objective() -> torch.Tensor:
                optimizer.zero_grad()
                pred = out(torch.tanh(hidden(Xt))).squeeze(1)
                loss = torch.mean((pred - yt) ** 2) + self.weight_decay * (
                    hidden.weight.pow(2).sum() + out.weight.pow(2).sum()
                )
                loss.backward()
                return loss

            optimizer.step(objective)
            self.loss_ = float(objective().detach())
        finally:
            torch.set_num_threads(threads)
            torch.use_deterministic_algorithms(deterministic)

        self.W1_ = hidden.weight.detach().numpy().T.copy()
        self.b1_ = hidden.bias.detach().numpy().copy()
        self.w2_ = out.weight.detach().numpy()[0].copy()
        self.b2_ = float(out.bias.detach().numpy()[0])
        return self

    def score(self, table: GoalTable) -> np.ndarray:
        X = self._features(table)
        Z = self.scaler_.transform(X)
        pred = np.tanh(Z @ self.W1_ + self.b1_) @ self.w2_ + self.b2_
        return pred * self.y_scale_ + self.y_mean_
