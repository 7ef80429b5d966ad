# MADDPG (seed 002, Table 1 where it applies): lr 0.01, gamma 0.95, batch 1024 joint samples, 2 x 64 ReLU,
# tau 0.01, updates every 100 env steps (openai/maddpg), Gumbel-softmax exploration. n_envs counts env copies.
# Set `local_critic: true` for the papers' DDPG.
default:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: 0.01
  gamma: 0.95
  batch_size: 1024
  tau: 0.01
  train_freq: 100
  learning_starts: 40960
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.ReLU}

DefenseAttack-2v2-v0: &defense_maddpg
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  learning_rate: 0.01
  gamma: 0.95
  batch_size: 1024
  tau: 0.01
  train_freq: 100
  learning_starts: 40960
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.ReLU}
DefenseAttack-3v2-v0: *defense_maddpg
DefenseAttack-5v3-v0: *defense_maddpg
DefenseAttack-6v4-v0: *defense_maddpg
