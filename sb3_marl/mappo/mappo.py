"""MAPPO: PPO whose value function sees the joint observation of the agent's env copy (centralized critic)."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_marl.common.opponent_critic import critic_opponents, env_opponents
from sb3_marl.mappo.policies import MAPPOPolicy, joint_observations, rollout_observation_space
from sb3_marl.vec_env.layout import AgentLayout, EnvLayout, layout_of

SelfMAPPO = TypeVar("SelfMAPPO", bound="MAPPO")


def agent_layout(env: Any) -> AgentLayout:
    """
    :param env: a VecEnv (wrappers forward ``layout``)
    :return: its ``AgentLayout``
    :raises ValueError: if it has none, or if the layout does not describe its slots
    """
    return layout_of(env, "MAPPO")


class JointObservationWrapper(VecEnvWrapper):
    """
    Gives every slot its rollout row ``[own | joint observation of its copy | one-hot agent id]`` (MAPPO's input), or
    with ``n_opponents`` ``[own | joint observation of its copy | the other team's observations | one-hot agent id]``.

    On a done slot, ``info["terminal_observation"]`` becomes the row built from the copy's observations at that step
    (terminal ones for the agents that are done, current ones for the others), so SB3's time-out bootstrapping
    evaluates the centralized critic on the true last joint observation.

    The other team (team training on a :class:`~sb3_marl.vec_env.team_vec_env.TeamVecEnv`, SPEC B12): its block of a
    row holds its observations at the same time step, from the view's ``opponent_observations()`` after every reset
    and step (so the first row of a new episode has the opponents' reset observations), and in a terminal row its
    terminal observations (``info["opponent_next_obs"]`` of the copy's first slot).

    :param venv: a multi-agent VecEnv (``sb3_marl.make_vec_env``), or a team view for ``n_opponents > 0``
    :param n_opponents: agents of the other team per copy that the rows include (0: own team only)
    """

    def __init__(self, venv: VecEnv, n_opponents: int = 0) -> None:
        self.n_agents = agent_layout(venv).n_agents
        self.n_opponents = int(n_opponents)
        if self.n_opponents:
            given = env_opponents(venv)
            if given != self.n_opponents or not callable(getattr(venv, "opponent_observations", None)):
                raise ValueError(
                    f"a MAPPO critic that sees {self.n_opponents} opponents per copy needs a team view of a two-team env "
                    f"with as many (sb3_marl.vec_env.team_vec_env.TeamVecEnv); this env has n_opponents={given}"
                )
        space = rollout_observation_space(venv.observation_space, self.n_agents, self.n_opponents)  # type: ignore[arg-type]
        super().__init__(venv, observation_space=space)

    def opponent_block(self) -> np.ndarray | None:
        """:return: ``(n_copies, n_opponents, d)``: the other team's current observations (None without opponents)"""
        if not self.n_opponents:
            return None
        return np.asarray(self.venv.opponent_observations())  # type: ignore[attr-defined]  # a TeamVecEnv (checked)

    def rows(self, obs: np.ndarray) -> np.ndarray:
        """
        :param obs: the env's current ``(num_envs, d)`` observations (of the last reset or step)
        :return: their rollout rows, with the other team's observations of the same time step
        """
        return joint_observations(np.asarray(obs), self.n_agents, self.opponent_block())

    def reset(self) -> np.ndarray:
        """:return: the rollout rows of the first observations"""
        return self.rows(np.asarray(self.venv.reset()))

    def step_wait(self) -> VecEnvStepReturn:
        """:return: rollout rows, rewards, dones and infos (joint terminal observations)"""
        obs, rewards, dones, infos = self.venv.step_wait()
        obs = np.asarray(obs)
        if dones.any():
            infos = self._joint_terminal_observations(obs, dones, list(infos))
        return self.rows(obs), rewards, dones, infos

    def _joint_terminal_observations(
        self, obs: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]
    ) -> list[dict[str, Any]]:
        n = self.n_agents
        for copy in np.unique(np.flatnonzero(dones) // n).tolist():
            slots = range(copy * n, copy * n + n)
            finals = [infos[s].get("terminal_observation") if dones[s] else None for s in slots]
            last = np.stack([obs[s] if final is None else np.asarray(final) for s, final in zip(slots, finals, strict=True)])
            opponents = None
            if self.n_opponents:
                if "opponent_next_obs" not in infos[copy * n]:
                    raise KeyError(
                        f"slot {copy * n}'s info has no 'opponent_next_obs': the opponents' terminal observations come "
                        "from a TeamVecEnv's step infos (sb3_marl.vec_env.team_vec_env)"
                    )
                opponents = np.asarray(infos[copy * n]["opponent_next_obs"])[None]
            rows = joint_observations(last, n, opponents)
            for k, (slot, final) in enumerate(zip(slots, finals, strict=True)):
                if final is not None:
                    infos[slot] = {**infos[slot], "terminal_observation": rows[k]}
        return infos


class MAPPO(PPO):
    """
    Multi-Agent PPO (MAPPO) with a centralized critic and decentralized actors, parameters shared by the agents.

    Paper: Yu et al. 2022, "The Surprising Effectiveness of PPO in Cooperative Multi-Agent Games",
    https://arxiv.org/abs/2103.01955

    Differences from SB3's PPO: the value of agent ``j`` is ``V(o_1 .. o_N, onehot(j))``, the observations of all the
    agents of its env copy at the same step (concatenated in agent order) plus its one-hot id, while the actor still
    sees only ``o_j``, so execution stays decentralized. The env must be a multi-agent VecEnv with an ``AgentLayout``
    (``sb3_marl.make_vec_env``: slot ``i = copy * n_agents + agent``).

    Team training (a :class:`~sb3_marl.vec_env.team_vec_env.TeamVecEnv` view with ``n_opponents = K > 0``, SPEC B12:
    every critic sees both teams): the value of agent ``j`` is ``V(o_1 .. o_N, p_1 .. p_K, onehot(j))``, with
    ``p_1 .. p_K`` the other team's observations at the same time step; ``critic_sees_opponents=False`` keeps the
    critic on its own team (:mod:`sb3_marl.common.opponent_critic`, as MADDPG's). The actor is unchanged, so a zip
    trained in a team loads alone and acts on one agent's observations.

    How: collection runs the env through a :class:`JointObservationWrapper`, so SB3's rollout loop, rollout buffer
    and ``PPO.train`` run unchanged on rows ``[o_j | o_1 .. o_N | onehot(j)]`` (shuffled minibatches keep every row's
    joint observation), and :class:`~sb3_marl.mappo.policies.MAPPOPolicy` gives the actor the first ``d`` columns and
    the critic the rest. The model's ``observation_space``, ``get_env()`` and the saved zip keep the per-agent space,
    so ``predict`` takes the VecEnv's own ``(num_envs, d)`` observations (or one agent's ``(d,)``) with or without an
    env, and ``sb3_marl.saving`` compares zip and env as for the other algorithms.

    :param policy: The policy model to use (``"MlpPolicy"`` = :class:`~sb3_marl.mappo.policies.MAPPOPolicy`)
    :param env: The multi-agent VecEnv to learn from (``sb3_marl.make_vec_env``)
    :param learning_rate: The learning rate, it can be a function of the current progress remaining (from 1 to 0)
    :param n_steps: The number of steps to run for each VecEnv slot per update
        (the rollout buffer holds ``n_steps * n_copies * n_agents`` rows)
    :param batch_size: Minibatch size
    :param n_epochs: Number of epoch when optimizing the surrogate loss
    :param gamma: Discount factor
    :param gae_lambda: Factor for trade-off of bias vs variance for Generalized Advantage Estimator
    :param clip_range: Clipping parameter, it can be a function of the current progress remaining (from 1 to 0)
    :param clip_range_vf: Clipping parameter for the value function, it can be a function of the current progress
        remaining (from 1 to 0). ``None``: no clipping. This clipping depends on the reward scaling.
    :param normalize_advantage: Whether to normalize or not the advantage
    :param ent_coef: Entropy coefficient for the loss calculation
    :param vf_coef: Value function coefficient for the loss calculation
    :param max_grad_norm: The maximum value for the gradient clipping
    :param use_sde: Whether to use generalized State Dependent Exploration (gSDE) instead of action noise exploration
    :param sde_sample_freq: Sample a new noise matrix every n steps when using gSDE
        Default: -1 (only sample at the beginning of the rollout)
    :param rollout_buffer_class: Rollout buffer class to use (``None``: SB3's ``RolloutBuffer``); it is built on the
        space of the rollout rows
    :param rollout_buffer_kwargs: Keyword arguments to pass to the rollout buffer on creation
    :param target_kl: Limit the KL divergence between updates (``None``: no limit)
    :param stats_window_size: Window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation (``n_agents`` is taken from
        the env's layout)
    :param verbose: Verbosity level: 0 for no output, 1 for info messages (such as device or wrappers used), 2 for
        debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
        Setting it to auto, the code will be run on the GPU if possible.
    :param critic_sees_opponents: on a team view (``env.n_opponents > 0``), whether the critic also reads the other
        team's observations (SPEC B12); ignored on an env without opponents
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MAPPOPolicy}
    env_layout: ClassVar[EnvLayout] = "joint"
    policy: MAPPOPolicy
    #: agents per env copy (from the env's layout; saved in the zip)
    n_agents: int
    #: agents of the other team per copy that the critic sees (team training; saved in the zip)
    n_opponents: int

    def __init__(
        self,
        policy: str | type[MAPPOPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        critic_sees_opponents: bool = True,
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=n_epochs,
            gamma=gamma,
            gae_lambda=gae_lambda,
            clip_range=clip_range,
            clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            target_kl=target_kl,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        # 0 = not known yet: BaseAlgorithm.load builds the model without an env, then restores the saved value.
        self.n_agents = agent_layout(self.env).n_agents if self.env is not None else 0
        self.critic_sees_opponents = critic_sees_opponents
        self.n_opponents = self._opponents_of(self.env) if self.env is not None else 0
        self._joint_vec_env: JointObservationWrapper | None = None
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if self.n_agents < 1:
            raise ValueError("MAPPO needs the number of agents per copy: pass a VecEnv built by sb3_marl.make_vec_env")
        if self.env is not None:
            self._check_layout(self.env)
        for key, value in (("n_agents", self.n_agents), ("n_opponents", self.n_opponents)):
            given = self.policy_kwargs.get(key, value)
            if given != value:
                raise ValueError(f"policy_kwargs {key}={given} contradicts the env ({value} per copy)")
        # The policy gets n_agents / n_opponents from the env; policy_kwargs stays what the user passed (and what the
        # zip records).
        user_policy_kwargs = self.policy_kwargs
        self.policy_kwargs = {**user_policy_kwargs, "n_agents": self.n_agents, "n_opponents": self.n_opponents}
        try:
            super()._setup_model()
        finally:
            self.policy_kwargs = user_policy_kwargs
        assert self.rollout_buffer_class is not None
        # SB3 sized the buffer for per-agent observations; it stores the rollout rows [own | joint | id].
        self.rollout_buffer = self.rollout_buffer_class(
            self.n_steps,
            self.policy.rollout_observation_space,
            self.action_space,
            device=self.device,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            n_envs=self.n_envs,
            **self.rollout_buffer_kwargs,
        )

    def _opponents_of(self, env: Any) -> int:
        """:return: the other team's agents per copy that the critic reads on ``env`` (0 off team views)"""
        return critic_opponents(env, self.critic_sees_opponents)

    def _check_layout(self, env: Any) -> AgentLayout:
        layout = agent_layout(env)
        if self.n_agents and layout.n_agents != self.n_agents:
            raise ValueError(
                f"this MAPPO model's critic reads {self.n_agents} agents per copy, the env has {layout.n_agents} "
                f"{list(layout.agents)}: build the env of the scenario the model was trained on"
            )
        return layout

    def _check_opponents(self, env: Any) -> None:
        """Learning needs the env the critic was built for: a team view with as many opponents, or none."""
        given = self._opponents_of(env)
        if given != self.n_opponents:
            raise ValueError(
                f"this MAPPO critic reads {self.n_opponents} opponents per copy, the env gives {given} "
                "(team training: a TeamVecEnv of the same two-team scenario, sb3_marl.vec_env.team_vec_env; "
                "critic_sees_opponents=False keeps a critic on its own team): train it on the kind of env it was built on"
            )

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """
        :param env: a multi-agent VecEnv with the trained number of agents per copy
        :param force_reset: reset the env before the next rollout
        """
        self._check_layout(env)
        super().set_env(env, force_reset=force_reset)

    def collect_rollouts(
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer, n_rollout_steps: int
    ) -> bool:
        """SB3's rollout loop, run on the rollout rows of :class:`JointObservationWrapper` (see the class docstring)."""
        if self._joint_vec_env is None or self._joint_vec_env.venv is not env:
            self._check_layout(env)
            self._check_opponents(env)
            self._joint_vec_env = JointObservationWrapper(env, self.n_opponents)
        if isinstance(self._last_obs, np.ndarray) and self._last_obs.shape[-1] == self.policy.own_dim:
            # _setup_learn reset the user's env: turn its first observations into rollout rows (with the opponents'
            # observations of that reset)
            self._last_obs = self._joint_vec_env.rows(self._last_obs)
        return super().collect_rollouts(self._joint_vec_env, callback, rollout_buffer, n_rollout_steps)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_joint_vec_env"]

    def learn(
        self: SelfMAPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MAPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMAPPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
