"""VDN: value decomposition over the agents of each env copy, on top of SB3's DQN."""

from __future__ import annotations

from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.dqn.dqn import DQN
from torch.nn import functional as F

from sb3_marl.common import JointReplayBuffer, JointSamples
from sb3_marl.vdn.policies import AgentIds, MlpPolicy, VDNPolicy, VDNQNetwork
from sb3_marl.vec_env.layout import EnvLayout, layout_of

SelfVDN = TypeVar("SelfVDN", bound="VDN")

TeamReward = Literal["sum", "mean"]
_TEAM_REWARDS = ("sum", "mean")


class VDN(DQN):
    """
    Value Decomposition Networks (VDN)

    Paper: https://arxiv.org/abs/1706.05296 (Sunehag et al., 2018)

    Differences from SB3's DQN:

    - one Q-network shared by the agents of a copy, reading the agent's observation plus a one-hot agent id
      (``VDNPolicy``); execution stays decentralized: ``predict`` on the VecEnv's observations acts per slot;
    - the joint action value is the sum of the agents' values, ``Q_tot = sum_j Q(o_j, j, a_j)`` (eq. 1 of the
      paper), trained by a TD loss on the team reward ``r_team = sum_j r_j`` with the target
      ``r_team + gamma * (1 - done) * sum_j max_a Q_target(o'_j, j, a)`` (``done``: any agent of the copy
      terminated; time-outs bootstrap);
    - transitions come from a ``JointReplayBuffer``: ``batch_size`` counts (copy, step) samples, each holding every
      agent's transition;
    - the env must be a multi-agent VecEnv from ``sb3_marl.make_vec_env`` (``env_layout = "joint"``); ``n_agents``
      comes from its ``layout``. Steps, ``buffer_size``, ``learning_starts`` and ``target_update_interval`` count
      VecEnv slots (agent transitions), as SB3 does for any VecEnv; n-step returns are not supported.

    :param policy: The policy model to use (``MlpPolicy``, i.e. ``VDNPolicy``)
    :param env: The multi-agent VecEnv to learn from (``sb3_marl.make_vec_env``)
    :param learning_rate: The learning rate, it can be a function
        of the current progress remaining (from 1 to 0)
    :param buffer_size: size of the replay buffer (agent transitions, over all slots)
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
    :param batch_size: Minibatch size for each gradient update, in joint samples (one copy at one step)
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1) default 1 for hard update
    :param gamma: the discount factor
    :param train_freq: Update the model every ``train_freq`` steps. Alternatively pass a tuple of frequency and unit
        like ``(5, "step")`` or ``(2, "episode")``.
    :param gradient_steps: How many gradient steps to do after each rollout (see ``train_freq``)
        Set to ``-1`` means to do as many gradient steps as steps done in the environment
        during the rollout.
    :param replay_buffer_class: Replay buffer class to use: ``JointReplayBuffer`` (``None``) or a subclass of it
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation
        (``n_agents`` is set from the env)
    :param optimize_memory_usage: Enable a memory efficient variant of the replay buffer
        at a cost of more complexity.
        See https://github.com/DLR-RM/stable-baselines3/issues/37#issuecomment-637501195
    :param target_update_interval: update the target network every ``target_update_interval``
        environment steps.
    :param exploration_fraction: fraction of entire training period over which the exploration rate is reduced
    :param exploration_initial_eps: initial value of random action probability
    :param exploration_final_eps: final value of random action probability
    :param max_grad_norm: The maximum value for the gradient clipping
    :param team_reward: how the agents' rewards of a copy make the team reward: ``"sum"`` (the paper's
        ``sum_j r_j``) or ``"mean"``
    :param stats_window_size: Window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation, e.g. ``net_arch`` or
        ``use_agent_id=False`` (plain parameter sharing); ``n_agents`` is set from the env
    :param verbose: Verbosity level: 0 for no output, 1 for info messages (such as device or wrappers used), 2 for
        debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
        Setting it to auto, the code will be run on the GPU if possible.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    env_layout: ClassVar[EnvLayout] = "joint"
    q_net: VDNQNetwork
    q_net_target: VDNQNetwork
    policy: VDNPolicy

    def __init__(
        self,
        policy: str | type[VDNPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
        buffer_size: int = 1_000_000,  # 1e6
        learning_starts: int = 100,
        batch_size: int = 32,
        tau: float = 1.0,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        target_update_interval: int = 10000,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        max_grad_norm: float = 10,
        team_reward: TeamReward = "sum",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if team_reward not in _TEAM_REWARDS:
            raise ValueError(f"VDN: team_reward must be one of {_TEAM_REWARDS}, got {team_reward!r}")
        self.team_reward = team_reward
        #: agents per env copy: read from ``env.layout`` in ``_setup_model`` (restored from the zip without an env)
        self.n_agents = 0
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=1,
            target_update_interval=target_update_interval,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    def _env_n_agents(self, env: Any) -> int:
        """:return: agents per copy of a multi-agent VecEnv (checked against the model's)"""
        return layout_of(env, "VDN", self.n_agents).n_agents

    def _setup_model(self) -> None:
        if self.env is not None:
            self.n_agents = self._env_n_agents(self.env)
        elif not self.n_agents:
            raise ValueError("VDN needs an env built with sb3_marl.make_vec_env to read n_agents from its layout")
        if not (isinstance(self.policy_class, type) and issubclass(self.policy_class, VDNPolicy)):
            raise TypeError(f"VDN needs a VDNPolicy (e.g. 'MlpPolicy'), got {self.policy_class}")
        if self.replay_buffer_class is None:
            self.replay_buffer_class = JointReplayBuffer
        elif not issubclass(self.replay_buffer_class, JointReplayBuffer):
            raise TypeError(
                f"VDN samples joint transitions: replay_buffer_class must be a JointReplayBuffer, "
                f"got {self.replay_buffer_class.__name__}"
            )
        given = self.policy_kwargs.get("n_agents")
        if given is not None and given != self.n_agents:
            raise ValueError(f"VDN: policy_kwargs n_agents={given} but the env has {self.n_agents} agents per copy")
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_agents": self.n_agents}
        self.policy_kwargs = {**self.policy_kwargs, "n_agents": self.n_agents}
        super()._setup_model()

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """
        :param env: a multi-agent VecEnv with as many agents per copy (and slots) as the model's
        :param force_reset: force a ``reset()`` before training
        """
        self._env_n_agents(env)
        super().set_env(env, force_reset)

    def _joint_buffer(self) -> JointReplayBuffer:
        if not isinstance(self.replay_buffer, JointReplayBuffer):
            raise TypeError(f"VDN needs a JointReplayBuffer, got {type(self.replay_buffer).__name__}")
        return self.replay_buffer

    def q_tot(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        Joint action value of joint samples: ``Q_tot = sum_j Q(o_j, j, a_j)`` (eq. 1 of the paper).

        :param observations: ``(B, n_agents, *obs_shape)``
        :param actions: ``(B, n_agents)`` or ``(B, n_agents, 1)`` discrete actions
        :return: ``(B, 1)``
        """
        q_values = self.policy.joint_q_values(observations)  # (B, N, n_actions)
        index = actions.long().reshape(*q_values.shape[:2], 1)
        return th.gather(q_values, dim=2, index=index).sum(dim=1)

    def team_rewards(self, rewards: th.Tensor) -> th.Tensor:
        """
        :param rewards: ``(B, n_agents)`` per-agent rewards
        :return: ``(B, 1)`` team reward (sum or mean over the agents, see ``team_reward``)
        """
        if self.team_reward == "mean":
            return rewards.mean(dim=1, keepdim=True)
        return rewards.sum(dim=1, keepdim=True)

    def td_target(self, replay_data: JointSamples) -> th.Tensor:
        """
        TD target of ``Q_tot``: ``r_team + gamma * (1 - done) * sum_j max_a Q_target(o'_j, j, a)``.
        Since ``Q_tot`` is a sum, its max over joint actions is the sum of the agents' maxima.

        :param replay_data: joint samples
        :return: ``(B, 1)``
        """
        with th.no_grad():
            next_q_values = self.policy.joint_q_values(replay_data.next_observations, target=True)
            next_q_tot = next_q_values.max(dim=2).values.sum(dim=1, keepdim=True)
            # the copy's episode ends when any agent terminates (time-outs are already excluded from dones)
            dones = replay_data.dones.max(dim=1, keepdim=True).values
            return self.team_rewards(replay_data.rewards) + (1 - dones) * self.gamma * next_q_tot

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update learning rate according to schedule
        self._update_learning_rate(self.policy.optimizer)
        replay_buffer = self._joint_buffer()

        losses, q_tots = [], []
        for _ in range(gradient_steps):
            replay_data = replay_buffer.sample_joint(batch_size, env=self._vec_normalize_env)
            target_q_tot = self.td_target(replay_data)
            q_tot = self.q_tot(replay_data.observations, replay_data.actions)
            # Compute Huber loss (less sensitive to outliers)
            loss = F.smooth_l1_loss(q_tot, target_q_tot)
            losses.append(loss.item())
            q_tots.append(q_tot.mean().item())

            # Optimize the policy
            self.policy.optimizer.zero_grad()
            loss.backward()
            # Clip gradient norm
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        # Increase update counter
        self._n_updates += gradient_steps

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
        self.logger.record("train/q_tot", np.mean(q_tots))

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        agent_ids: AgentIds | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Epsilon-greedy per-agent actions (DQN's ``predict``), with the agent ids of the observations.

        :param observation: per-agent observations; a batch is read as VecEnv slots (row ``i`` is agent
            ``i % n_agents``) unless ``agent_ids`` is given
        :param state: unused (no recurrent state)
        :param episode_start: unused
        :param deterministic: greedy actions, without exploration
        :param agent_ids: agent index of each observation (needed for one observation or a batch in another order)
        :return: the actions and ``state``
        """
        if not deterministic and np.random.rand() < self.exploration_rate:
            if self.policy.is_vectorized_observation(observation):
                first = observation[next(iter(observation))] if isinstance(observation, dict) else observation
                return np.array([self.action_space.sample() for _ in range(first.shape[0])]), state
            return np.array(self.action_space.sample()), state
        return self.policy.predict(observation, state, episode_start, deterministic, agent_ids=agent_ids)

    def learn(
        self: SelfVDN,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "VDN",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfVDN:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
