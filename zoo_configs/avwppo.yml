# AVW-PPO (seed 001, SPEC 2.4): PPO + an auxiliary value head (aux_value: mean | min | none) + the wind-guided reward
# term w_wind * h * cos(heading - upwind) added from the env's infos (w_wind: 0 = none). aux_value: none, w_wind: 0
# and env_kwargs {wind_obs: false} is plain PPO without wind information; the ablation grid
# (python -m sb3_marl.experiments osl) sets these switches per method.
# SPEC 2.3 memory: frame_stack 4 (SB3's VecFrameStack) turns the 27-value observation into 108 inputs.
# SPEC 2.4 table: 8 copies x 256 steps = 2048 samples per update, batch 256, 10 epochs, lr 3e-4 linearly decayed,
# gamma 0.99, GAE 0.95, clip 0.2, ent 0.01, vf 0.5, grad norm 0.5, three [128, 128] tanh MLPs (actor, V1, V2),
# 3e6 steps per condition.
default: &odor_avwppo
  n_envs: 8
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  frame_stack: 4
  aux_value: mean
  w_wind: 0.2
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
OdorSource-Low-v0: *odor_avwppo
OdorSource-Medium-v0: *odor_avwppo
OdorSource-High-v0: *odor_avwppo
OdorSource-Obstacles-Wind0.25-v0: *odor_avwppo
OdorSource-Obstacles-Wind0.5-v0: *odor_avwppo
OdorSource-Obstacles-Wind1.0-v0: *odor_avwppo
OdorSource-Mixed-v0: *odor_avwppo
