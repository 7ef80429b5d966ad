# QR-DQN with a shared quantile network (sb3-contrib).
default:
  n_envs: 1
  n_timesteps: !!float 1e5
  policy: MlpPolicy

mpe2/simple_spread_v3:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  learning_rate: 5e-4
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 1000
  exploration_fraction: 0.3
  exploration_final_eps: 0.05
  policy_kwargs: {net_arch: [64, 64]}
  env_kwargs: {N: 3, max_cycles: 25}

mpe2/simple_tag_v3:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: MlpPolicy
  pad_observations: true
  agent_indicator: type
  learning_rate: 5e-4
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  exploration_fraction: 0.3
  env_kwargs: {num_good: 1, num_adversaries: 3, num_obstacles: 2, max_cycles: 25}
