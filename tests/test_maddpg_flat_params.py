"""Flat parameter buffers (``sb3_marl.maddpg.flat_params``): torch's Adam, clipping and SB3's Polyak update, bit for bit."""

from __future__ import annotations

import copy
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.utils import polyak_update
from torch import nn

import envs  # noqa: F401  (registers the ids)
from sb3_marl import make_vec_env
from sb3_marl.maddpg import MADDPG
from sb3_marl.maddpg.flat_params import FlatAdam, FlatNet, polyak_update_flat_
from sb3_marl.saving import load, save_model

#: odd sizes: most tensors end in a scalar tail of torch's vectorized loops, which the flat buffer runs in vector lanes
SHAPES = [(7, 13), (7,), (16, 7), (16,), (1, 16), (1,), (5, 3)]


def params(seed: int) -> list[nn.Parameter]:
    gen = th.Generator().manual_seed(seed)
    return [nn.Parameter(th.randn(shape, generator=gen)) for shape in SHAPES]


def grads(step: int, scale: float) -> list[th.Tensor]:
    gen = th.Generator().manual_seed(1000 + step)
    return [th.randn(shape, generator=gen) * scale for shape in SHAPES]


def shares(tensor: th.Tensor, flat: th.Tensor) -> bool:
    return tensor.untyped_storage().data_ptr() == flat.untyped_storage().data_ptr()


def member_sizes(path: Path) -> dict[str, int]:
    """:return: the uncompressed size of each tensor file of a zip"""
    with zipfile.ZipFile(path) as archive:
        return {info.filename: info.file_size for info in archive.infolist() if info.filename.endswith(".pth")}


def assert_same(first: Sequence[th.Tensor], second: Sequence[th.Tensor]) -> None:
    assert all(th.equal(a.detach(), b.detach()) for a, b in zip(first, second, strict=True))


@pytest.mark.parametrize("kwargs", [{}, {"lr": 3e-3, "betas": (0.8, 0.95), "eps": 1e-6}])
def test_flat_adam_clip_and_polyak_are_torch_s(kwargs: dict[str, object]) -> None:
    reference, flat_params = params(0), params(0)
    ref_targets, flat_targets = params(1), params(1)
    ref_opt = th.optim.Adam(reference, **kwargs)  # type: ignore[arg-type]
    net, target = FlatNet(flat_params), FlatNet(flat_targets)
    adam = FlatAdam(th.optim.Adam(flat_params, **kwargs), net)  # type: ignore[arg-type]
    assert adam.applies() and all(shares(p, net.values) for p in flat_params)  # views of the buffer
    for step in range(60):
        scale = 10.0 if step % 3 == 0 else 0.01  # clipped and unclipped steps
        for param, grad in zip(reference, grads(step, scale), strict=True):
            param.grad = grad.clone()
        for view, grad in zip(net.grads, grads(step, scale), strict=True):
            view.copy_(grad)
        th.nn.utils.clip_grad_norm_(reference, 0.5)
        net.clip_grad_norm_(0.5)
        assert_same([p.grad for p in reference], net.grads)  # type: ignore[misc]
        ref_opt.step()
        adam.step()
        polyak_update(reference, ref_targets, 0.01)
        polyak_update_flat_(net, target, 0.01)
        assert_same(reference, flat_params)
        assert_same(ref_targets, flat_targets)
    moments = [(ref_opt.state[a], adam.optimizer.state[b]) for a, b in zip(reference, flat_params, strict=True)]
    for ours, theirs in moments:
        assert ours.keys() == theirs.keys() and all(th.equal(ours[key], theirs[key]) for key in ours)


def test_flat_adam_takes_over_a_loaded_state_and_falls_back_to_torch() -> None:
    """A state from ``load_state_dict`` (a resumed run) is copied in; settings it does not reproduce use torch's step."""
    reference, flat_params = params(0), params(0)
    ref_opt = th.optim.Adam(reference, lr=1e-2)
    for step in range(5):
        for param, grad in zip(reference, grads(step, 0.1), strict=True):
            param.grad = grad
        ref_opt.step()
    for dst, src in zip(flat_params, reference, strict=True):
        dst.data.copy_(src.data)
    net = FlatNet(flat_params)
    optimizer = th.optim.Adam(flat_params, lr=1e-2)
    optimizer.load_state_dict(copy.deepcopy(ref_opt.state_dict()))
    adam = FlatAdam(optimizer, net)
    for step in range(5, 12):
        for param, grad in zip(reference, grads(step, 0.1), strict=True):
            param.grad = grad
        for view, grad in zip(net.grads, grads(step, 0.1), strict=True):
            view.copy_(grad)
        ref_opt.step()
        adam.step()
    assert_same(reference, flat_params)
    assert float(optimizer.state[flat_params[0]]["step"]) == 12
    decayed = FlatAdam(th.optim.Adam(params(2), weight_decay=0.1), FlatNet(params(2)))
    assert not decayed.applies()


def test_flat_buffers_save_and_load_as_before(tmp_path: Path) -> None:
    """After fused steps (parameters and Adam moments are views of flat buffers) a zip holds what it held before, and
    a loaded model trains on with the same numbers as the model that saved it (the buffers' storages, saved whole, are
    the tensors themselves: no file grows)."""
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    kwargs = {"learning_starts": 64, "batch_size": 32, "train_freq": 4, "device": "cpu", "policy_kwargs": {"net_arch": [16]}}
    model = MADDPG("MlpPolicy", env, seed=0, **kwargs)  # type: ignore[arg-type]
    model.learn(256)
    fused = model._fused_step()
    assert fused is not None and fused.nets is not None
    assert all(shares(p, fused.nets["critic"].values) for p in model.policy.critic.parameters())
    save_model(model, tmp_path / "flat.zip", env)
    copy_state = {k: v.clone() for k, v in model.policy.state_dict().items()}
    plain = MADDPG("MlpPolicy", env, seed=0, **kwargs)  # type: ignore[arg-type]
    plain.train = plain._train_autograd  # type: ignore[method-assign]
    plain.learn(256)
    del plain.train  # the instance attribute would be saved
    assert plain._fused_step() is not None and not shares(next(plain.policy.parameters()), fused.nets["actor"].values)
    save_model(plain, tmp_path / "plain.zip", env)  # tensors stored one by one
    flat_sizes, plain_sizes = member_sizes(tmp_path / "flat.zip"), member_sizes(tmp_path / "plain.zip")
    assert flat_sizes.keys() == plain_sizes.keys() and all(flat_sizes[k] <= 1.05 * plain_sizes[k] for k in flat_sizes)
    loaded = load(tmp_path / "flat.zip", env=env, device="cpu")  # the safe loader reads the flat storages
    assert isinstance(loaded, MADDPG)
    loaded.set_logger(model.logger)
    assert all(th.equal(a, b) for a, b in zip(loaded.policy.state_dict().values(), copy_state.values(), strict=True))
    for trained in (model, loaded):
        trained.replay_buffer = copy.deepcopy(model.replay_buffer)
        np.random.seed(3)
        th.manual_seed(3)
        trained.train(4, 32)
    assert all(th.equal(a, b) for a, b in zip(model.policy.parameters(), loaded.policy.parameters(), strict=True))


def test_reassigned_parameter_data_rebuilds_the_step() -> None:
    """A parameter given a new ``.data`` is no longer a view of the buffer: the next step is built afresh."""
    env = make_vec_env("DefenseAttack-2v2-v0", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, seed=0, learning_starts=64, batch_size=32, device="cpu")
    built = model._fused_step()
    assert built is not None and built.built_for(model.policy)
    weight = model.policy.critic._first_layer().weight
    weight.data = weight.data.clone()
    assert not built.built_for(model.policy) and model._fused_step() is not built
