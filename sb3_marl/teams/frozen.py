"""
A frozen team (``teams.<team>.frozen: true``): its model plays in the team run but never learns.

:func:`play_frozen` is SB3's ``learn`` loop of the model's family without the training: the model collects with its
own policy from the first step (sampling, as in training, with no random warm-up: ``learning_starts`` does not apply),
its counters, episode statistics, logs and callbacks advance as in a learning run, so the other team meets it at every
joint step and team checkpoints and resumption work unchanged; but it takes no gradient step, updates no target
network and adds nothing to its replay buffer. Its parameters stay bit-identical to its start (a fresh model, a warm
start or a clone). The model is not modified: saved, it is the model it was.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

__all__ = ["NoReplay", "play_frozen"]


class NoReplay:
    """A replay buffer that keeps nothing (the ``replay_buffer`` a frozen off-policy model collects into)."""

    def add(self, *args: Any, **kwargs: Any) -> None:
        """Drop the transition."""


def play_frozen(
    model: BaseAlgorithm,
    total_timesteps: int,
    callback: Any = None,
    log_interval: int = 4,
    tb_log_name: str = "run",
    reset_num_timesteps: bool = True,
    progress_bar: bool = False,
) -> BaseAlgorithm:
    """
    ``model.learn`` without learning (see the module docstring); the arguments are ``learn``'s.

    :param model: an off-policy or on-policy SB3 model
    :param total_timesteps: agent-steps to play
    :param callback: SB3 callback(s)
    :param log_interval: SB3's ``log_interval`` (episodes for off-policy models, rollouts for on-policy ones)
    :param tb_log_name: the TensorBoard run name
    :param reset_num_timesteps: False to continue a resumed run's counters
    :param progress_bar: SB3's progress bar
    :return: the model
    :raises TypeError: for a model of neither family
    """
    if not isinstance(model, OffPolicyAlgorithm | OnPolicyAlgorithm):
        raise TypeError(f"a frozen team needs an off-policy or on-policy SB3 model, got a {type(model).__name__}")
    total_timesteps, callback = model._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
    callback.on_training_start(locals(), globals())
    assert model.env is not None
    iteration = 0
    while model.num_timesteps < total_timesteps:
        if isinstance(model, OffPolicyAlgorithm):
            rollout = model.collect_rollouts(
                model.env,
                train_freq=model.train_freq,  # type: ignore[arg-type]  # a TrainFreq after _setup_learn
                action_noise=model.action_noise,
                callback=callback,
                learning_starts=0,
                replay_buffer=NoReplay(),  # type: ignore[arg-type]
                log_interval=log_interval,
            )
            if not rollout.continue_training:
                break
        else:
            if not model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps):
                break
            iteration += 1
            model._update_current_progress_remaining(model.num_timesteps, total_timesteps)
            if log_interval is not None and iteration % log_interval == 0:
                model.dump_logs(iteration)
    callback.on_training_end()
    return model
