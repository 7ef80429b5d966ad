"""
MADDPG's gradient step written out by hand: the same operations as autograd's, with every large intermediate in a
buffer that is allocated once and reused.

The networks are small (2 x 64) and the batches large (1024 copy-steps x N agents), so a step of the autograd
version (``MADDPG._train_autograd``) spends most of its time allocating, filling and freeing ``(B N, 64)`` tensors
and bookkeeping the graph, and in its actor update also computes the critic's weight gradients, which nothing uses.
:class:`FusedStep` runs the forward passes into reused buffers (activations in place) and their backward passes as
the matrix products of autograd's formulas (``addmm``'s ``mm_mat1_backward`` / ``mm_mat2_backward``, ReLU's
``threshold_backward``, softmax's ``_softmax_backward_data``, the own-action einsum of
``MADDPGCritic.own_action_q`` as its batched product), in the same order, so the gradients, and the parameters
after any number of steps, are the same numbers, bit for bit, as the autograd version's on the same samples and
noise (``tests/test_maddpg_fused_step.py``). The parameters of each network are views of one buffer
(:mod:`sb3_marl.maddpg.flat_params`), so that :meth:`FusedStep.update`'s clipping, Adam step and Polyak update are a
few whole-buffer operations, with the same numbers as the per-tensor ones. The layers' passes are in
:mod:`sb3_marl.maddpg.fused_layers`; which operations may run on several threads, in :mod:`sb3_marl.maddpg.threads`.
"""

from __future__ import annotations

from collections.abc import Callable

import torch as th
from torch.nn import functional as F

from sb3_marl.common.joint_replay_buffer import JointSamples
from sb3_marl.maddpg.flat_params import FlatAdam, FlatNet, polyak_update_flat_
from sb3_marl.maddpg.fused_layers import (
    LinearStack,
    Workspace,
    backward_layers,
    clip_grad_norm_,
    forward_layers,
    polyak_update_,
    softmax_grad,
)
from sb3_marl.maddpg.policies import MADDPGCritic, MADDPGPolicy, gumbel_softmax
from sb3_marl.maddpg.threads import serial_if, serial_product, serial_reduction


class FusedStep:
    """
    The gradients of a :class:`~sb3_marl.maddpg.MADDPG` step without autograd's graph: :meth:`critic_gradients`,
    then (after the critic's update) :meth:`actor_gradients` on the same samples. Built for a policy whose networks
    it supports (:meth:`supports`); its buffers live as long as it does.

    :param policy: the model's policy
    """

    def __init__(self, policy: MADDPGPolicy) -> None:
        self.policy = policy
        stacks = [LinearStack.of(net) for net in (policy.actor, policy.actor_target)]
        stacks += [LinearStack.of(critic.q_net) for critic in (policy.critic, policy.critic_target)]
        assert all(stack is not None for stack in stacks), "FusedStep.supports(policy) first"
        self.actor, self.actor_target, self.critic, self.critic_target = stacks  # type: ignore[assignment]
        self.ws = Workspace()
        #: the parameters the stacks were read from (a policy whose modules were replaced needs a new step)
        self.parameters = list(policy.parameters())
        #: :func:`clip_grad_norm_` applies (one device and dtype), else torch's
        self.one_kind = len({(p.device, p.dtype) for p in self.parameters}) == 1
        #: each network's parameters (and gradients) as views of one buffer, where they are of one device and dtype
        self.nets: dict[str, FlatNet] | None = None
        #: Adam's step on those buffers (``None``: the optimizers' own steps)
        self.adams: dict[str, FlatAdam] | None = None
        self.critic_grads: dict[th.Tensor, th.Tensor] = {p: th.empty_like(p) for p in policy.critic.parameters()}
        self.actor_grads: dict[th.Tensor, th.Tensor] = {p: th.empty_like(p) for p in policy.actor.parameters()}
        if self.one_kind:
            modules = {"actor": policy.actor, "critic": policy.critic}
            modules.update(actor_target=policy.actor_target, critic_target=policy.critic_target)
            self.nets = {name: FlatNet(list(module.parameters())) for name, module in modules.items()}
            self.adams = {
                name: FlatAdam(getattr(policy, f"{name}_optimizer"), self.nets[name]) for name in ("actor", "critic")
            }
            self.critic_grads = dict(zip(self.nets["critic"].params, self.nets["critic"].grads, strict=True))
            self.actor_grads = dict(zip(self.nets["actor"].params, self.nets["actor"].grads, strict=True))
        self._joint: tuple[JointSamples, th.Tensor] | None = None

    actor: LinearStack
    actor_target: LinearStack
    critic: LinearStack
    critic_target: LinearStack

    def built_for(self, policy: MADDPGPolicy) -> bool:
        """:return: whether this step was built for ``policy`` as it is now (the same modules and parameters)"""
        current = list(policy.parameters())
        return (
            policy is self.policy
            and len(current) == len(self.parameters)
            and all(a is b for a, b in zip(current, self.parameters, strict=True))
            and (self.nets is None or all(net.intact() for net in self.nets.values()))
        )

    @staticmethod
    def supports(policy: MADDPGPolicy) -> bool:
        """:return: whether the actor and critic are MLPs of supported activations (else the autograd step runs)"""
        if not isinstance(policy.critic, MADDPGCritic) or not isinstance(policy.critic_target, MADDPGCritic):
            return False
        nets = (policy.actor, policy.actor_target, policy.critic.q_net, policy.critic_target.q_net)
        return all(LinearStack.of(net) is not None for net in nets)

    def _critic_pre(
        self,
        critic: MADDPGCritic,
        stack: LinearStack,
        data: tuple[th.Tensor, th.Tensor, th.Tensor | None, th.Tensor | None],
        key: str,
        change: th.Tensor | None = None,
        joint: th.Tensor | None = None,
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        The first layer of :class:`MADDPGCritic`'s forward (centralized: the joint part once per sample, then each
        agent's id column; local: ``[o_j, a_j]``).

        :param data: observations ``(B, N, d)``, actions ``(B, N, a)``, the opponents' observations and actions
        :param change: ``(B, N, H)`` added to the joint part before the id columns (``own_action_q``'s own action)
        :param joint: the joint input of these samples if it is at hand (centralized)
        :return: ``(input, pre-activation (B N, H))``; the input is ``(B, D)`` joint (centralized) or ``(B N, D)``
        """
        obs, actions, opp_obs, opp_actions = data
        batch, n = obs.shape[0], critic.n_agents
        first = stack.layers[0]
        hidden = first.out_features
        if critic.local:
            x = th.cat([obs, actions], dim=-1, out=self.ws.get(f"{key}x", (batch, n, first.in_features), obs))
            x = x.view(batch * n, -1)
            pre = self.ws.get(f"{key}pre", (batch * n, hidden), x)
            with serial_product(batch * n):
                th.addmm(first.bias, x, first.weight.T, out=pre)
            return x, pre
        if joint is None:
            parts = [critic._joint_obs(obs, opp_obs), actions.reshape(batch, -1), critic._opp_actions(opp_actions, batch)]
            width = sum(part.shape[-1] for part in parts)
            joint = th.cat(parts, dim=-1, out=self.ws.get(f"{key}joint", (batch, width), obs))
        width = joint.shape[-1]
        shared = self.ws.get(f"{key}shared", (batch, hidden), obs)
        with serial_product(batch):
            th.addmm(first.bias, joint, first.weight[:, :width].T, out=shared)
        pre = self.ws.get(f"{key}pre", (batch, n, hidden), obs)
        ids = first.weight[:, -n:].T.contiguous()  # (N, H): a strided operand would slow the broadcast sum down
        if change is None:
            th.add(shared[:, None, :], ids, out=pre)
        else:  # own_action_q's order: (shared + change) + id columns
            th.add(shared[:, None, :], change, out=pre).add_(ids)
        return joint, pre.view(batch * n, hidden)

    def _q(self, stack: LinearStack, pre: th.Tensor, key: str) -> list[th.Tensor]:
        """:return: :func:`forward_layers` from the critic's second layer on (the last entry is ``Q``, ``(B N, 1)``)"""
        if len(stack.layers) > 1:
            stack.activate_(pre)
        return forward_layers(stack, 1, pre, self.ws, key)

    def _actor(self, stack: LinearStack, obs: th.Tensor, key: str) -> list[th.Tensor]:
        return forward_layers(stack, 0, obs.reshape(-1, obs.shape[-1]), self.ws, key)

    def clip(self, grads: dict[th.Tensor, th.Tensor], max_norm: float) -> None:
        """Clip the gradients of :meth:`critic_gradients` or :meth:`actor_gradients` as torch's ``clip_grad_norm_``."""
        if self.one_kind:
            clip_grad_norm_(list(grads.values()), max_norm)
        else:
            th.nn.utils.clip_grad_norm_(list(grads), max_norm)

    def update(self, which: str, max_norm: float, tau: float) -> None:
        """
        After :meth:`critic_gradients` (``which="critic"``) or :meth:`actor_gradients` (``"actor"``): clip the
        gradients (torch's ``clip_grad_norm_``), take the optimizer's step and the Polyak update of the target, as
        ``MADDPG._train_autograd`` does.

        :param which: ``critic`` or ``actor``
        :param max_norm: gradient norm clipping
        :param tau: soft target update coefficient
        """
        policy = self.policy
        if self.nets is not None and self.adams is not None:
            net = self.nets[which]
            net.clip_grad_norm_(max_norm)
            self.adams[which].step()
            polyak_update_flat_(net, self.nets[f"{which}_target"], tau)
            return
        grads, optimizer = (
            (self.critic_grads, policy.critic_optimizer) if which == "critic" else (self.actor_grads, policy.actor_optimizer)
        )
        self.clip(grads, max_norm)
        optimizer.step()
        source, target = (policy.critic, policy.critic_target) if which == "critic" else (policy.actor, policy.actor_target)
        polyak_update_(list(source.parameters()), list(target.parameters()), tau)

    def critic_gradients(
        self, data: JointSamples, gamma: float, opponent_next_actions: Callable[[], th.Tensor | None]
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        The critic's gradient of ``mse(Q(o, a), r + gamma (1 - d) Q'(o', a'))``, ``a'`` Gumbel-softmax samples of the
        target actor, into the critic parameters' ``.grad``.

        :param data: joint samples
        :param gamma: discount factor
        :param opponent_next_actions: the other team's next actions (called after the target actor's samples are
            drawn, as the autograd step does, so that both draw the same random numbers)
        :return: the loss and the mean Q value
        """
        policy, ws = self.policy, self.ws
        batch, n = data.observations.shape[:2]
        with th.no_grad():
            next_logits = self._actor(self.actor_target, data.next_observations, "ta")[-1]
            next_actions = gumbel_softmax(next_logits.view(batch, n, -1))
            with serial_if(True):  # another model's forward pass: not one of this step's operations
                opp_next = opponent_next_actions()
            next_inputs = (data.next_observations, next_actions, data.opponent_next_observations, opp_next)
            _, pre = self._critic_pre(policy.critic_target, self.critic_target, next_inputs, "tc")
            next_q = self._q(self.critic_target, pre, "tc")[-1].view(batch, n)
            target = data.rewards + (1 - data.dones) * gamma * next_q
            inputs = (data.observations, data.actions, data.opponent_observations, data.opponent_actions)
            x, pre = self._critic_pre(policy.critic, self.critic, inputs, "c")
            self._joint = (data, x)  # the actor's own-action pass has the same joint input
            outs = self._q(self.critic, pre, "c")
            q = outs[-1].view(batch, n)
            with serial_reduction(q.numel()):
                loss, q_mean = F.mse_loss(q, target), q.mean()
            # mse_loss_backward: (input - target) * 2 / numel
            grad = th.sub(q, target, out=ws.get("mse", (batch, n), q)).mul_(2.0 / q.numel()).view(-1, 1)
            grad = backward_layers(self.critic, 1, outs, grad, ws, "dc", self.critic_grads)
            self._first_layer_gradients(policy.critic, x, grad.view(batch, n, -1))
        self._attach(self.critic_grads)
        return loss, q_mean

    @staticmethod
    def _attach(grads: dict[th.Tensor, th.Tensor]) -> None:
        for param, buffer in grads.items():
            if param.grad is not buffer:
                param.grad = buffer

    def _first_layer_gradients(self, critic: MADDPGCritic, x: th.Tensor, grad: th.Tensor) -> None:
        """Weight and bias gradients of the critic's first layer from its pre-activation gradient ``(B, N, H)``."""
        first = self.critic.layers[0]
        weight, bias = self.critic_grads[first.weight], self.critic_grads[first.bias]
        if critic.local:
            flat = grad.reshape(-1, grad.shape[-1])
            with serial_product(flat.shape[1]):
                th.mm(flat.T, x, out=weight)
            th.sum(flat, 0, out=bias)
            return
        n, width = critic.n_agents, x.shape[-1]
        shared = th.sum(grad, 1, out=self.ws.get("dshared", (grad.shape[0], grad.shape[-1]), grad))
        weight.zero_()
        # the joint columns are a slice of the weight, not column-major: autograd's mm_mat2_backward is mat1.T @ grad
        with serial_product(width):
            weight[:, :width] = th.mm(x.T, shared, out=self.ws.get("dwjoint", (width, grad.shape[-1]), grad)).T
        weight[:, -n:] = grad.sum(0).T
        th.sum(shared, 0, out=bias)

    def actor_gradients(self, data: JointSamples, logits_reg: float, weight: th.Tensor | None = None) -> th.Tensor:
        """
        The actor's gradient of ``-Q_j(o, a_1..pi(o_j)..a_N) + logits_reg * mean(logits^2)`` (means weighted by
        ``weight``, e.g. over the active agents only) into the actor parameters' ``.grad``; the critic's weights are
        constants here.

        :param data: the joint samples of :meth:`critic_gradients`
        :param logits_reg: weight of the logits regularizer
        :param weight: ``(B, N)`` weights that sum to 1 (None: the mean)
        :return: the loss
        """
        ws, critic = self.ws, self.policy.critic
        obs, actions = data.observations, data.actions
        batch, n, action_dim = actions.shape
        with th.no_grad():
            # the target passes' buffers ("ta", "tc", "dc") are free again: reusing them keeps the step's memory small
            outs = self._actor(self.actor, obs, "ta")
            logits = outs[-1].view(batch, n, action_dim)
            own = gumbel_softmax(logits)
            delta = own - actions
            opponents = (data.opponent_observations, data.opponent_actions)
            if critic.local:
                _, pre = self._critic_pre(critic, self.critic, (obs, own, *opponents), "tc")
            else:
                first = self.critic.layers[0]
                start = critic.n_agents * obs.shape[-1] + critic.n_opponents * obs.shape[-1]
                # own_action_q's einsum("bna,hna->bnh", own - actions, columns) is this batched product over agents
                columns = first.weight[:, start : start + n * action_dim].reshape(-1, n, action_dim).permute(1, 0, 2)
                change = ws.get("qchange", (n, batch, columns.shape[1]), obs)
                with serial_product(batch):
                    th.bmm(delta.transpose(0, 1), columns.transpose(1, 2), out=change)
                joint = self._joint[1] if self._joint is not None and self._joint[0] is data else None
                _, pre = self._critic_pre(critic, self.critic, (obs, actions, *opponents), "tc", change.transpose(0, 1), joint)
            critic_outs = self._q(self.critic, pre, "tc")
            q = critic_outs[-1].view(batch, n)
            with serial_reduction(logits.numel()):
                loss = (
                    -(q * weight).sum() + logits_reg * ((logits**2).mean(-1) * weight).sum()
                    if weight is not None
                    else -q.mean() + logits_reg * (logits**2).mean()
                )
            if weight is not None:
                grad_q = -weight
                grad_reg = ((logits_reg * weight) / action_dim)[..., None] * (2 * logits)
            else:
                grad_q = th.full_like(q, -1.0 / q.numel())
                grad_reg = ((th.ones((), dtype=logits.dtype) * logits_reg) / logits.numel()) * (2 * logits)
            grad = backward_layers(self.critic, 1, critic_outs, grad_q.view(-1, 1), ws, "dc", None)
            with serial_product(batch):  # rows of each agent's product (local: of all agents)
                if critic.local:
                    grad_own = th.mm(grad, self.critic.layers[0].weight)[:, obs.shape[-1] :].reshape(batch, n, action_dim)
                else:  # the einsum's backward
                    grad_own = th.bmm(grad.view(batch, n, -1).transpose(0, 1), columns).transpose(0, 1)
            grad_logits = softmax_grad(grad_own, own).add_(grad_reg)
            backward_layers(self.actor, 0, outs, grad_logits.view(batch * n, -1), ws, "da", self.actor_grads)
        self._attach(self.actor_grads)
        return loss
