"""
The pieces of :class:`~sb3_marl.maddpg.fused_step.FusedStep`: an MLP's layers, reused buffers, and the forward and
backward passes of its layers written as the operations autograd runs for ``addmm`` and the activations.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import torch as th
from torch import nn

from sb3_marl.maddpg.threads import serial_product

#: activations the hand-written passes know: their in-place forward and autograd's backward (from the output)
_ACTIVATIONS: dict[type[nn.Module], tuple[Callable[[th.Tensor], th.Tensor], Callable[[th.Tensor, th.Tensor], th.Tensor]]] = {
    nn.ReLU: (th.relu_, lambda grad, out: th.ops.aten.threshold_backward.grad_input(grad, out, 0, grad_input=grad)),
    nn.Tanh: (th.tanh_, lambda grad, out: th.ops.aten.tanh_backward.grad_input(grad, out, grad_input=grad)),
}


class LinearStack(NamedTuple):
    """An MLP as SB3's ``create_mlp`` builds it: ``Linear, act, Linear, act, ..., Linear``."""

    layers: list[nn.Linear]
    activation: type[nn.Module] | None

    @staticmethod
    def of(net: nn.Module) -> LinearStack | None:
        """:return: the stack of ``net``, or ``None`` if it is another kind of network (the autograd step runs)"""
        if not isinstance(net, nn.Sequential) or len(net) % 2 != 1:
            return None
        layers = [layer for layer in list(net)[0::2] if type(layer) is nn.Linear and layer.bias is not None]
        kinds = {type(module) for module in list(net)[1::2]}
        if len(layers) != (len(net) + 1) // 2 or len(kinds) > 1:
            return None
        activation = kinds.pop() if kinds else None
        if activation is not None and activation not in _ACTIVATIONS:
            return None
        return LinearStack(layers, activation)

    def activate_(self, tensor: th.Tensor) -> None:
        """Apply the activation in place."""
        if self.activation is not None:
            _ACTIVATIONS[self.activation][0](tensor)

    def activation_backward_(self, grad: th.Tensor, out: th.Tensor) -> th.Tensor:
        """:return: ``grad``, overwritten with the gradient before the activation (given its output ``out``)"""
        assert self.activation is not None
        return _ACTIVATIONS[self.activation][1](grad, out)


class Workspace:
    """Buffers by name, allocated on first use and whenever the shape asked for changes."""

    def __init__(self) -> None:
        self.buffers: dict[str, th.Tensor] = {}

    def get(self, name: str, shape: tuple[int, ...], like: th.Tensor) -> th.Tensor:
        """:return: an uninitialised buffer of ``shape`` with ``like``'s dtype and device"""
        buffer = self.buffers.get(name)
        if buffer is None or buffer.shape != shape or buffer.dtype != like.dtype or buffer.device != like.device:
            buffer = self.buffers[name] = th.empty(shape, dtype=like.dtype, device=like.device)
        return buffer


def forward_layers(stack: LinearStack, start: int, x: th.Tensor, ws: Workspace, key: str) -> list[th.Tensor]:
    """
    :param stack: the network
    :param start: first layer to run (``x`` is the activated output of the one before)
    :param x: ``(rows, in)`` input
    :param ws: buffers
    :param key: buffer names' prefix (passes whose outputs live at the same time need different keys)
    :return: the inputs of the layers from ``start`` on and the last output (activations applied in place)
    """
    outs = [x]
    last = len(stack.layers) - 1
    for i in range(start, last + 1):
        layer = stack.layers[i]
        out = ws.get(f"{key}{i}", (x.shape[0], layer.out_features), x)
        with serial_product(x.shape[0]):
            th.addmm(layer.bias, outs[-1], layer.weight.T, out=out)
        if i < last:
            stack.activate_(out)
        outs.append(out)
    return outs


def backward_layers(
    stack: LinearStack,
    start: int,
    outs: list[th.Tensor],
    grad: th.Tensor,
    ws: Workspace,
    key: str,
    grads: dict[th.Tensor, th.Tensor] | None,
) -> th.Tensor:
    """
    Backward pass through layers ``start..`` of a :func:`forward_layers` pass, as autograd computes ``addmm``'s.

    :param grad: gradient of the last output
    :param grads: parameter -> gradient buffer to fill (``None``: no weight gradients)
    :return: the gradient of the pre-activation of layer ``start - 1``; with ``start == 0``, of the input if no
        weight gradients are asked for (else the input's is not computed and the first layer's output's is returned)
    """
    for i in range(len(stack.layers) - 1, start - 1, -1):
        layer, inp = stack.layers[i], outs[i - start]
        if grads is not None:
            with serial_product(layer.out_features):
                th.mm(grad.T, inp, out=grads[layer.weight])
            th.sum(grad, 0, out=grads[layer.bias])
        if i == 0 and start == 0 and grads is not None:
            return grad  # the network's input needs no gradient
        grad_in = ws.get(f"{key}{i}", tuple(inp.shape), inp)
        if grad.shape[1] == 1:  # an outer product: the same products as mm's, without a K=1 matrix product
            th.mul(grad, layer.weight, out=grad_in)
        else:
            with serial_product(grad.shape[0]):
                th.mm(grad, layer.weight, out=grad_in)
        grad = stack.activation_backward_(grad_in, inp) if i > 0 else grad_in
    return grad


def clip_grad_norm_(grads: list[th.Tensor], max_norm: float) -> None:
    """torch's ``clip_grad_norm_`` (its multi-tensor operations) on gradients of one device and dtype."""
    total = th.linalg.vector_norm(th.stack(th._foreach_norm(grads, 2.0)), 2.0)
    th._foreach_mul_(grads, th.clamp(float(max_norm) / (total + 1e-6), max=1.0))


def polyak_update_(params: Sequence[th.Tensor], target_params: Sequence[th.Tensor], tau: float) -> None:
    """SB3's ``polyak_update`` (``target * (1 - tau) + tau * param``, the same operations) over all tensors at once."""
    with th.no_grad():
        th._foreach_mul_(list(target_params), 1 - tau)
        th._foreach_add_(list(target_params), list(params), alpha=tau)


def softmax_grad(grad: th.Tensor, output: th.Tensor) -> th.Tensor:
    """:return: softmax's backward over the last dim, as autograd's"""
    return th._softmax_backward_data(grad, output, -1, output.dtype)
