# RecurrentPPO (sb3-contrib) with parameter sharing.
default:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: MlpLstmPolicy

mpe2/simple_spread_v3:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpLstmPolicy
  n_steps: 128
  batch_size: 768
  gamma: 0.95
  learning_rate: 5e-4
  ent_coef: 0.01
  policy_kwargs: {net_arch: [64], lstm_hidden_size: 64}
  env_kwargs: {N: 3, max_cycles: 25}

mpe2/simple_tag_v3:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpLstmPolicy
  pad_observations: true
  agent_indicator: type
  n_steps: 128
  batch_size: 1024
  gamma: 0.95
  env_kwargs: {num_good: 1, num_adversaries: 3, num_obstacles: 2, max_cycles: 25}
