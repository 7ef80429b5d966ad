batch_size: 512
env_kwargs:
  attacker_order: threat
  event_bonus: 2.0
  status_in_obs: true
  time_in_obs: true
gamma: 0.95
gradient_steps: 2
learning_rate: 0.001
learning_starts: 20000
n_envs: 16
n_timesteps: 1000000
policy: MlpPolicy
policy_kwargs:
  activation_fn: nn.ReLU
  deterministic_action: argmax
  net_arch:
  - 64
  - 64
tau: 0.01
train_freq: 1
