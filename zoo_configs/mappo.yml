# MAPPO (centralized value function over the copy's joint observation). n_envs counts copies; n_timesteps agent-steps.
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

# Warehouse AGVs (seed 000), a comparison the paper does not have: MAPPO with IPPO's set-up (ppo.yml), the geodesic
# route to the target in the observation and as potential-based shaping, -1 per contact step; 1.5M agent-steps.
Warehouse-Small-5-v0: &warehouse_mappo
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
Warehouse-Large-5-v0: *warehouse_mappo
Warehouse-Small-10-v0: *warehouse_mappo
Warehouse-Large-10-v0: *warehouse_mappo

# Defense and attack (seed 002): the same set-up and budgets as ppo.yml's DefenseAttack blocks.
DefenseAttack-2v2-v0: &defense_mappo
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
DefenseAttack-3v2-v0: *defense_mappo
DefenseAttack-5v3-v0:
  <<: *defense_mappo
  batch_size: 1536
DefenseAttack-6v4-v0: *defense_mappo
DefenseAttackTeams-2v2-v0: *defense_mappo
DefenseAttackTeams-3v2-v0:
  <<: *defense_mappo
  batch_size: 1600
DefenseAttackTeams-5v3-v0: *defense_mappo
DefenseAttackTeams-6v4-v0:
  <<: *defense_mappo
  batch_size: 1600
