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

# Defense and attack (seed 002), tuned from Table 1: one gradient step every env step at lr 1e-3 (the paper's
# lr 0.01 every 100 steps barely learns in 1M agent-steps), and the env's options: +2 per capture / -2 per hit to
# every defender, t/T in the observation, attackers listed by threat with an active flag each. Evaluations use the
# unshaped game (MHR / MSR). Deterministic actions are the one-hot of the largest logit (`deterministic_action:
# argmax`, the mode of the categorical policy that the Gumbel-softmax samples relax); SPEC 0.2's softmax(logits)
# mixes headings and slows the defenders (2M-step 6v4 runs, 300 episodes: MHR / MSR 10.7 / 52.0% and 9.5 / 44.0%
# with softmax, 8.7 / 42.0% and 7.4 / 34.0% with argmax). The paper's own configuration is the `default` block plus
# `n_envs: 8` (the Table 2 runner's `maddpg` and `ddpg` rows pass it explicitly).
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
DefenseAttack-5v3-v0: *defense_maddpg
DefenseAttack-6v4-v0: *defense_maddpg

# Seed 000, tuned from SPEC 1.4 (the paper's set-up: 5000 episodes of 25 steps in one copy, batch 64, lr 1e-2,
# gamma 0.95, one gradient step per env step; the warehouse runner's `maddpg` row passes it explicitly). In one copy
# that is 125k gradient steps per run, about an hour here, and D_ep was still 13 after 1000 episodes. Here 8 copies
# (n_timesteps still counts 5000 copy episodes: 5000 x 25 x N agent-steps), batch 512, lr 3e-3, one gradient step per
# env step of the 8 copies, 8 range readings in the observation (shelves, walls, AGVs) and -0.25 per step an AGV
# touches a shelf or another AGV. learning_starts counts agent-steps: 1600 x N (64 x 25 joint samples).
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
  env_kwargs: {obs_rays: 8, collision_penalty: 0.25}
Warehouse-Large-5-v0: *warehouse_maddpg_5
Warehouse-Small-10-v0: &warehouse_maddpg_10
  <<: *warehouse_maddpg_5
  n_timesteps: !!float 1.25e6
  learning_starts: 16000
Warehouse-Large-10-v0: *warehouse_maddpg_10
