"""The evaluation callback of an Optuna trial: rl-zoo3's ``TrialEvalCallback`` on the multi-agent evaluator."""

from __future__ import annotations

from typing import Any

import optuna
from stable_baselines3.common.vec_env import VecEnv

from sb3_marl.evaluation import MultiAgentEvalCallback


def trial_eval_freq(n_timesteps: int, n_evaluations: int, n_copies: int, n_agents: int) -> int:
    """
    :param n_timesteps: agent-steps of the trial
    :param n_evaluations: evaluations per trial
    :param n_copies: env copies
    :param n_agents: agents per copy
    :return: the callback's ``eval_freq`` in ``env.step()`` calls, one call being ``copies x agents`` agent-steps
        (rl-zoo3 divides by copies only, so a 4-agent env would be evaluated 4 times too rarely)
    """
    return max(int(n_timesteps / max(n_evaluations, 1)) // max(n_copies * n_agents, 1), 1)


class MultiAgentTrialEvalCallback(MultiAgentEvalCallback):
    """
    Evaluate (episodes counted per env copy), report the mean return to the trial, and stop training when Optuna's
    pruner says so, like rl-zoo3's ``TrialEvalCallback``.

    :param eval_env: the evaluation env
    :param trial: the Optuna trial
    :param kwargs: ``MultiAgentEvalCallback`` arguments (``eval_freq`` in ``env.step()`` calls:
        see :func:`trial_eval_freq`)
    """

    def __init__(self, eval_env: VecEnv, trial: optuna.Trial, **kwargs: Any) -> None:
        super().__init__(eval_env, **kwargs)
        self.trial = trial
        self.eval_idx = 0
        self.is_pruned = False

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        continue_training = super()._on_step()
        self.eval_idx += 1
        self.trial.report(self.last_mean_reward, self.eval_idx)
        if self.trial.should_prune():
            self.is_pruned = True
            return False
        return continue_training
