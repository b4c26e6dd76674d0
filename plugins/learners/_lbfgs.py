"""L-BFGS with a strong-Wolfe line search, as ``torch.optim.LBFGS.step`` does it, for a closure that
computes its own gradient.

Not a plugin. ``torch.optim.LBFGS`` needs autograd and the ``torch.optim.Optimizer`` machinery: for
a network as small as :mod:`~harness_plugins.learners.neural_net`'s, their Python overhead costs
more than the arithmetic, and the first ``Optimizer`` built in a process imports ``torch._dynamo``
(about a second). :func:`minimize` is ``LBFGS.step`` (torch 2.13) line for line: the same tensor
operations on the same tensors in the same order, with torch's own line search
(``torch.optim.lbfgs._strong_wolfe``), so its iterates are bit for bit those of ``LBFGS.step``
(``tests/learners/test_lbfgs.py`` checks this against torch). The only change: the scalars of the
two-loop recursion are Python floats rather than 0-d tensors, which is the same IEEE arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch.optim.lbfgs import _strong_wolfe

Closure = Callable[[], tuple[float, torch.Tensor]]
"""``closure() -> (loss, flat_gradient)`` at the current parameters; the gradient is a new tensor,
the parameters' gradients concatenated in order (what ``LBFGS._gather_flat_grad`` returns)."""


def _add_grad(params: list[torch.Tensor], step_size, update: torch.Tensor) -> None:
    offset = 0
    for p in params:
        numel = p.numel()
        p.add_(update[offset:offset + numel].view_as(p), alpha=step_size)
        offset += numel


def _clone(params: list[torch.Tensor]) -> list[torch.Tensor]:
    return [p.clone(memory_format=torch.contiguous_format) for p in params]


def _set(params: list[torch.Tensor], data: list[torch.Tensor]) -> None:
    for p, d in zip(params, data, strict=True):
        p.copy_(d)


@torch.no_grad()
def minimize(closure: Closure, params: list[torch.Tensor], *, lr: float = 1.0, max_iter: int = 20,
             max_eval: int | None = None, tolerance_grad: float = 1e-7, tolerance_change: float = 1e-9,
             history_size: int = 100) -> int:
    """Minimise over ``params`` (updated in place) from their current values; one ``LBFGS.step``
    with ``line_search_fn="strong_wolfe"`` and the same defaults. Returns the function evaluations."""
    if max_eval is None:
        max_eval = max_iter * 5 // 4
    loss, flat_grad = closure()
    current_evals = 1
    if flat_grad.abs().max() <= tolerance_grad:
        return current_evals

    def obj_func(x, t, d):  # LBFGS._directional_evaluate
        _add_grad(params, t, d)
        value, grad = closure()
        _set(params, x)
        return value, grad

    old_dirs: list[torch.Tensor] = []
    old_stps: list[torch.Tensor] = []
    ro: list[float] = []
    al = [0.0] * history_size
    H_diag = 1.0
    d = t = prev_flat_grad = None
    n_iter = 0
    while n_iter < max_iter:
        n_iter += 1
        # descent direction
        if n_iter == 1:
            d = flat_grad.neg()
        else:
            y = flat_grad.sub(prev_flat_grad)
            s = d.mul(t)
            ys = float(y.dot(s))
            if ys > 1e-10:
                if len(old_dirs) == history_size:
                    old_dirs.pop(0)
                    old_stps.pop(0)
                    ro.pop(0)
                old_dirs.append(y)
                old_stps.append(s)
                ro.append(1.0 / ys)
                H_diag = ys / float(y.dot(y))
            num_old = len(old_dirs)
            q = flat_grad.neg()
            for i in range(num_old - 1, -1, -1):
                al[i] = float(old_stps[i].dot(q)) * ro[i]
                q.add_(old_dirs[i], alpha=-al[i])
            d = r = torch.mul(q, H_diag)
            for i in range(num_old):
                be_i = float(old_dirs[i].dot(r)) * ro[i]
                r.add_(old_stps[i], alpha=al[i] - be_i)
        if prev_flat_grad is None:
            prev_flat_grad = flat_grad.clone(memory_format=torch.contiguous_format)
        else:
            prev_flat_grad.copy_(flat_grad)
        prev_loss = loss

        # step length (the initial guess's types, tensor or float, are torch's: the line search sees the same)
        t = min(1.0, 1.0 / flat_grad.abs().sum()) * lr if n_iter == 1 else lr
        gtd = flat_grad.dot(d)
        if gtd > -tolerance_change:
            break
        loss, flat_grad, t, ls_func_evals = _strong_wolfe(
            obj_func, _clone(params), t, d, loss, flat_grad, gtd, max_ls=max_eval - current_evals
        )
        _add_grad(params, t, d)
        opt_cond = flat_grad.abs().max() <= tolerance_grad
        current_evals += ls_func_evals

        # stopping conditions, in torch's order
        if n_iter == max_iter:
            break
        if current_evals >= max_eval:
            break
        if opt_cond:
            break
        if d.mul(t).abs().max() <= tolerance_change:
            break
        if abs(loss - prev_loss) < tolerance_change:
            break
    return current_evals
