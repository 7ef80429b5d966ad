# MADDPG with the paper's Table 1 values (seed 002, openai/maddpg); `local_critic: true` makes it the papers' DDPG.
# n_envs counts env copies, n_timesteps agent-steps. Why each block holds its values: results/README.md.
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

# Defense and attack (seed 002), defenders against rule attackers: the tuned configuration with shaped env options
# and argmax deterministic actions (Table 2's `maddpg_tuned` rows; 5v3, the README's main job: `maddpg_2updates`).
DefenseAttack-2v2-v0: &defense_maddpg
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  gamma: 0.95
  batch_size: 1024
  tau: 0.01
  train_freq: 1
  learning_starts: 20000
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.ReLU, deterministic_action: argmax}
  env_kwargs: {event_bonus: 2.0, time_in_obs: true, attacker_order: threat, status_in_obs: true}
DefenseAttack-3v2-v0: *defense_maddpg
# Two gradient steps of 512 joint samples per env step (twice the updates per sample).
DefenseAttack-5v3-v0:
  <<: *defense_maddpg
  batch_size: 512
  gradient_steps: 2
DefenseAttack-6v4-v0: *defense_maddpg

# Warehouse AGVs (seed 000): the warehouse study's `maddpg_geodesic` rows, 5000 copy episodes of 25 steps
# (n_timesteps = 5000 x 25 x N agent-steps); env: range sensors, the geodesic route observed and as shaping, -1 per contact.
Warehouse-Small-5-v0: &warehouse_maddpg_5
  n_envs: 8
  n_timesteps: !!float 625e3
  policy: MlpPolicy
  learning_rate: !!float 3e-3
  gamma: 0.95
  batch_size: 512
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  learning_starts: 8000
  policy_kwargs: {net_arch: [64, 64], activation_fn: nn.ReLU}
  env_kwargs: {obs_rays: 8, geodesic_obs: true, geodesic_shaping: true, collision_penalty: 1.0}
Warehouse-Large-5-v0: *warehouse_maddpg_5
Warehouse-Small-10-v0: &warehouse_maddpg_10
  <<: *warehouse_maddpg_5
  n_timesteps: !!float 1.25e6
  learning_starts: 16000
Warehouse-Large-10-v0: *warehouse_maddpg_10
