# A2C with parameter sharing (the papers' "AC").
default:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: MlpPolicy

mpe2/simple_spread_v3:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_steps: 8
  gamma: 0.95
  learning_rate: 7e-4
  ent_coef: 0.01
  policy_kwargs: {net_arch: [64, 64]}
  env_kwargs: {N: 3, max_cycles: 25}

mpe2/simple_tag_v3:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  pad_observations: true
  agent_indicator: type
  n_steps: 8
  gamma: 0.95
  ent_coef: 0.01
  env_kwargs: {num_good: 1, num_adversaries: 3, num_obstacles: 2, max_cycles: 25}

# Seed 002's "AC": A2C with parameter sharing, lr 7e-4, n_steps 40 (SPEC 3.4).
DefenseAttack-2v2-v0: &defense_a2c
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_steps: 40
  gamma: 0.95
  learning_rate: 7e-4
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.ReLU}
DefenseAttack-3v2-v0: *defense_a2c
DefenseAttack-5v3-v0: *defense_a2c
DefenseAttack-6v4-v0: *defense_a2c
