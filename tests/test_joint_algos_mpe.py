"""MADDPG, VDN and MAPPO also train on the mpe2 cases of the algorithms x envs table (README)."""

from __future__ import annotations

from typing import Any

import pytest

from sb3_marl import MADDPG, MAPPO, VDN, make_vec_env

CASES: dict[str, dict[str, Any]] = {
    "mpe2/simple_spread_v3": {"env_kwargs": {"N": 2, "max_cycles": 25}},
    "mpe2/simple_tag_v3": {
        "env_kwargs": {"num_good": 1, "num_adversaries": 2, "num_obstacles": 0, "max_cycles": 25},
        "pad_observations": True,
        "agent_indicator": "type",
    },
}


@pytest.mark.parametrize("env_id", list(CASES))
@pytest.mark.parametrize("algo", [MADDPG, VDN, MAPPO])
def test_learns_on_mpe2(algo: type, env_id: str) -> None:
    case = {**CASES[env_id]}
    env_kwargs = dict(case.pop("env_kwargs"))
    if algo is MADDPG:
        env_kwargs["continuous_actions"] = True
    env = make_vec_env(env_id, n_envs=2, seed=0, env_kwargs=env_kwargs, **case)
    kwargs: dict[str, Any] = {"seed": 0, "device": "cpu", "policy_kwargs": {"net_arch": [16]}}
    if algo is MAPPO:
        kwargs.update(n_steps=32, batch_size=32, n_epochs=2)
    else:
        kwargs.update(learning_starts=64, batch_size=16, buffer_size=2000)
    model = algo("MlpPolicy", env, **kwargs)
    model.learn(256)
    assert model.num_timesteps >= 256
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert len(actions) == env.num_envs
