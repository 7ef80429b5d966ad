# PPO with parameter sharing (= IPPO). n_envs counts env copies; n_timesteps counts agent-steps.
default:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: MlpPolicy

mpe2/simple_spread_v3:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_steps: 128            # x 8 copies x 3 agents = 3072 samples per rollout
  batch_size: 768
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: 7e-4
  ent_coef: 0.01
  clip_range: 0.2
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.Tanh}
  env_kwargs: {N: 3, max_cycles: 25}

mpe2/simple_tag_v3:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  pad_observations: true
  agent_indicator: type
  n_steps: 128
  batch_size: 1024
  gamma: 0.95
  learning_rate: 5e-4
  ent_coef: 0.01
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.Tanh}
  env_kwargs: {num_good: 1, num_adversaries: 3, num_obstacles: 2, max_cycles: 25}

# Seed 000 (warehouse AGVs), a comparison the paper does not have: parameter-shared IPPO with the geodesic route to
# the target's parking point in the observation and as potential-based shaping, -1 per contact step; 1.5M agent-steps
# (12000 episodes of 5 AGVs, 6000 of 10). n_steps 100 = 4 episodes per rollout; batch 1000 divides 100 x 8 x N.
Warehouse-Small-5-v0: &warehouse_ppo
  n_envs: 8
  n_timesteps: !!float 1.5e6
  policy: MlpPolicy
  n_steps: 100
  batch_size: 1000
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.01
  clip_range: 0.2
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.Tanh}
  env_kwargs: {geodesic_obs: true, geodesic_shaping: true, collision_penalty: 1.0}
Warehouse-Large-5-v0: *warehouse_ppo
Warehouse-Small-10-v0: *warehouse_ppo
Warehouse-Large-10-v0: *warehouse_ppo

# Seed 002, rule attackers, defenders learn (parameter-shared IPPO). Table 1 where it applies: gamma 0.95,
# 64 units, ReLU, 40-step episodes. n_steps 160 = 4 episodes per rollout.
DefenseAttack-2v2-v0: &defense_ppo
  n_envs: 32
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_steps: 160
  batch_size: 1024
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.ReLU}
DefenseAttack-3v2-v0: *defense_ppo
DefenseAttack-5v3-v0:
  <<: *defense_ppo
  batch_size: 1536
DefenseAttack-6v4-v0: *defense_ppo
DefenseAttackTeams-2v2-v0: *defense_ppo
DefenseAttackTeams-3v2-v0:
  <<: *defense_ppo
  batch_size: 1600
DefenseAttackTeams-5v3-v0: *defense_ppo
DefenseAttackTeams-6v4-v0:
  <<: *defense_ppo
  batch_size: 1600

# Seed 001 (odor source localization): plain PPO with SPEC 2.4's hyperparameters (those of AVW-PPO without the
# auxiliary value head and the wind-guided reward; zoo_configs/avwppo.yml), frame_stack 4 (SPEC 2.3: 108 inputs).
OdorSource-Low-v0: &odor_ppo
  n_envs: 8
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  frame_stack: 4
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: lin_3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: {pi: [128, 128], vf: [128, 128]}, activation_fn: nn.Tanh}
OdorSource-Medium-v0: *odor_ppo
OdorSource-High-v0: *odor_ppo
OdorSource-Obstacles-Wind0.25-v0: *odor_ppo
OdorSource-Obstacles-Wind0.5-v0: *odor_ppo
OdorSource-Obstacles-Wind1.0-v0: *odor_ppo
OdorSource-Mixed-v0: *odor_ppo
# The large hall (issue 24): the same hyperparameters, not tuned.
OdorSource-Large-Low-v0: *odor_ppo
OdorSource-Large-Medium-v0: *odor_ppo
OdorSource-Large-High-v0: *odor_ppo
OdorSource-Large-Obstacles-Wind0.25-v0: *odor_ppo
OdorSource-Large-Obstacles-Wind0.5-v0: *odor_ppo
OdorSource-Large-Obstacles-Wind1.0-v0: *odor_ppo
