batch_size: 1000
clip_range: 0.2
ent_coef: 0.01
env_kwargs:
  collision_penalty: 1.0
  geodesic_obs: true
  geodesic_shaping: true
  shaping_gamma: 0.95
gae_lambda: 0.95
gamma: 0.95
learning_rate: 0.0003
n_envs: 8
n_epochs: 10
n_steps: 100
n_timesteps: 3000000
policy: MlpPolicy
policy_kwargs:
  activation_fn: nn.Tanh
  net_arch:
  - 64
  - 64
