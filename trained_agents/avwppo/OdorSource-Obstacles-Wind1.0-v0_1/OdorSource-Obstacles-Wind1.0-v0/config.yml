aux_value: mean
batch_size: 256
clip_range: 0.2
ent_coef: 0.01
frame_stack: 4
gae_lambda: 0.95
gamma: 0.99
learning_rate: lin_3e-4
max_grad_norm: 0.5
n_envs: 8
n_epochs: 10
n_steps: 256
n_timesteps: 3000000
policy: MlpPolicy
policy_kwargs:
  activation_fn: nn.Tanh
  net_arch:
    pi:
    - 128
    - 128
    vf:
    - 128
    - 128
vf_coef: 0.5
w_wind: 0.2
