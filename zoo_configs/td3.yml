# Off-policy actor-critic with a shared actor and a local critic (continuous MPE actions).
default:
  n_envs: 1
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  env_kwargs: {continuous_actions: true}

mpe2/simple_spread_v3:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  learning_rate: 1e-3
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  noise_type: normal
  noise_std: 0.1
  train_freq: 4
  gradient_steps: 2
  policy_kwargs: {net_arch: [64, 64]}
  env_kwargs: {N: 3, max_cycles: 25, continuous_actions: true}

mpe2/simple_tag_v3:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  pad_observations: true
  agent_indicator: type
  learning_rate: 1e-3
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  noise_type: normal
  noise_std: 0.1
  env_kwargs: {num_good: 1, num_adversaries: 3, num_obstacles: 2, max_cycles: 25, continuous_actions: true}
