"""
A network's parameters as views of one flat buffer, so that Adam, the gradient clipping and the Polyak update each
run a handful of whole-buffer operations instead of a few per parameter tensor.

The networks of :class:`~sb3_marl.maddpg.MADDPG` are small (a few thousand weights), so per-tensor optimizer steps
cost far more in dispatch than in arithmetic. Every operation here is elementwise (the gradient norms stay per
tensor), and torch's elementwise kernels give each element the same result whether it sits in a vector lane or in
a loop's scalar tail, so the numbers are those of torch's own per-tensor Adam (``_single_tensor_adam``), of
``clip_grad_norm_`` and of SB3's ``polyak_update``, bit for bit (``tests/test_maddpg_flat_params.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
from torch import nn


def flatten_(params: Sequence[nn.Parameter]) -> th.Tensor:
    """
    Move the parameters' values into one new buffer and make each parameter a view of it.

    :param params: parameters of one device and dtype
    :return: the buffer (the parameters' values, concatenated)
    """
    flat = th.cat([param.detach().reshape(-1) for param in params]) if params else th.zeros(0)
    for param, view in zip(params, views(flat, params), strict=True):
        param.data = view
    return flat


def views(flat: th.Tensor, shapes_of: Sequence[th.Tensor]) -> list[th.Tensor]:
    """:return: views of consecutive pieces of ``flat`` with the shapes of ``shapes_of``"""
    out, start = [], 0
    for tensor in shapes_of:
        out.append(flat[start : start + tensor.numel()].view(tensor.shape))
        start += tensor.numel()
    return out


class FlatNet:
    """
    One network's parameters as views of :attr:`values` and their gradients as views of :attr:`grad`.

    :param params: the network's parameters (one device and dtype); their values move into :attr:`values`
    """

    def __init__(self, params: Sequence[nn.Parameter]) -> None:
        self.params = list(params)
        self.values = flatten_(self.params)
        self.grad = th.zeros_like(self.values)
        self.grads = views(self.grad, self.params)
        self._pointers = [param.data_ptr() for param in self.params]

    def intact(self) -> bool:
        """:return: whether every parameter is still its view (nobody assigned a new ``.data``)"""
        return all(param.data_ptr() == ptr for param, ptr in zip(self.params, self._pointers, strict=True))

    def attach_grads(self) -> None:
        """Make the gradient views the parameters' ``.grad`` (what torch's optimizer would read)."""
        for param, grad in zip(self.params, self.grads, strict=True):
            if param.grad is not grad:
                param.grad = grad

    def clip_grad_norm_(self, max_norm: float) -> None:
        """torch's ``clip_grad_norm_`` of the gradients: the per-tensor norms, their norm, one scaling of the buffer."""
        total = th.linalg.vector_norm(th.stack(th._foreach_norm(self.grads, 2.0)), 2.0)
        self.grad.mul_(th.clamp(float(max_norm) / (total + 1e-6), max=1.0))


def polyak_update_flat_(net: FlatNet, target: FlatNet, tau: float) -> None:
    """SB3's ``polyak_update`` (``target * (1 - tau) + tau * param``, the same two operations) on whole buffers."""
    with th.no_grad():
        target.values.mul_(1 - tau)
        target.values.add_(net.values, alpha=tau)


class FlatAdam:
    """
    torch's Adam step for the parameters of a :class:`FlatNet`, on flat moment buffers that the optimizer's state
    holds views of (so that it saves, loads and resumes as before).

    It applies to a plain ``th.optim.Adam`` on CPU with one parameter group (the net's parameters in order), no
    weight decay, amsgrad, maximize, capturable, differentiable, fused or foreach mode; else :meth:`step` runs the
    optimizer's own ``step``. A state the optimizer got from ``load_state_dict`` is copied into the flat buffers at
    the next step.

    :param optimizer: the network's optimizer
    :param net: the network's flat parameters and gradients
    """

    def __init__(self, optimizer: th.optim.Optimizer, net: FlatNet) -> None:
        self.optimizer = optimizer
        self.net = net
        self.exp_avg = th.zeros_like(net.values)
        self.exp_avg_sq = th.zeros_like(net.values)
        self.exp_avgs = views(self.exp_avg, net.params)
        self.exp_avg_sqs = views(self.exp_avg_sq, net.params)
        self._denom = th.empty_like(net.values)
        self.steps: list[th.Tensor] = []

    def applies(self) -> bool:
        """:return: whether the optimizer's settings are those this step reproduces"""
        optimizer = self.optimizer
        if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1:
            return False
        group = optimizer.param_groups[0]
        plain = not any(group.get(key) for key in ("amsgrad", "maximize", "capturable", "differentiable", "fused", "foreach"))
        same = len(group["params"]) == len(self.net.params) and all(
            a is b for a, b in zip(group["params"], self.net.params, strict=True)
        )
        return (
            plain
            and same
            and group["weight_decay"] == 0
            and not group.get("decoupled_weight_decay", False)
            and self.net.values.device.type == "cpu"
            and not any(isinstance(value, th.Tensor) for value in (group["lr"], *group["betas"]))
        )

    def _bound(self) -> bool:
        state = self.optimizer.state
        if len(self.steps) != len(self.net.params):
            return False
        return all(
            state[p].get("exp_avg") is m and state[p].get("exp_avg_sq") is v and state[p].get("step") is step
            for p, m, v, step in zip(self.net.params, self.exp_avgs, self.exp_avg_sqs, self.steps, strict=True)
        )

    def _bind(self) -> bool:
        """Take over the optimizer's state (its values, or Adam's initial zeros); :return: whether it could"""
        state = self.optimizer.state
        entries = [state[p] for p in self.net.params]
        if any(entry and not {"step", "exp_avg", "exp_avg_sq"} <= set(entry) for entry in entries):
            return False
        steps = [float(entry["step"]) for entry in entries if entry]
        if len(set(steps)) > 1 or (steps and len(steps) != len(entries)):
            return False
        for entry, m, v in zip(entries, self.exp_avgs, self.exp_avg_sqs, strict=True):
            if entry:
                m.copy_(entry["exp_avg"])
                v.copy_(entry["exp_avg_sq"])
            else:  # Adam's lazy initialization
                entry["step"] = th.tensor(0.0, dtype=th.float64 if th.get_default_dtype() == th.float64 else th.float32)
                m.zero_()
                v.zero_()
            entry["exp_avg"], entry["exp_avg_sq"] = m, v
        self.steps = [entry["step"] for entry in entries]
        return True

    def step(self) -> None:
        """One Adam step with the gradients of :attr:`net` (torch's ``_single_tensor_adam``, on the whole buffer)."""
        if not self.applies() or (not self._bound() and not self._bind()):
            self.net.attach_grads()
            self.optimizer.step()
            return
        group = self.optimizer.param_groups[0]
        lr, (beta1, beta2), eps = group["lr"], group["betas"], group["eps"]
        th._foreach_add_(self.steps, 1)
        step = self.steps[0].item()
        grad = self.net.grad
        with th.no_grad():
            self.exp_avg.lerp_(grad, 1 - beta1)
            self.exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
            bias_correction1 = 1 - beta1**step
            bias_correction2 = 1 - beta2**step
            step_size = lr / bias_correction1
            bias_correction2_sqrt = bias_correction2**0.5
            denom = th.sqrt(self.exp_avg_sq, out=self._denom).div_(bias_correction2_sqrt).add_(eps)
            self.net.values.addcdiv_(self.exp_avg, denom, value=-step_size)
