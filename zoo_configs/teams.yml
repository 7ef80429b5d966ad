# Team training (seed 002, Table 3): learned attackers against learned defenders in one run, one model per team,
# each acting on and learning from its own team's slots (sb3_marl.teams). `train.py --algo teams --env <id>`.
# Its own file rather than a block of maddpg.yml: a block holds two models, each of any registered algorithm
# (`teams.<team>.algo`), and the schema differs (sb3_marl.config.load_team_hyperparams).
# n_envs counts env copies; n_timesteps counts agent-steps of the shared env (every attacker and defender of every
# copy); learning_starts and buffer_size of a team count that team's agent-steps, as for a single model.
# Set `local_critic: true` in a team for the papers' DDPG. `-params attacker.learning_rate:1e-3` sets one team's key.

# The paper's configuration (Table 1, as zoo_configs/maddpg.yml's default block): MADDPG against MADDPG, lr 0.01,
# an update every 100 env steps, batch 1024 joint samples, 2 x 64 ReLU, 1000 episodes-worth of warm-up.
default:
  n_envs: 8
  n_timesteps: !!float 2e6
  teams:
    attacker: &paper_team
      algo: maddpg
      policy: MlpPolicy
      learning_rate: 0.01
      gamma: 0.95
      batch_size: 1024
      tau: 0.01
      train_freq: 100
      learning_starts: 40960
      buffer_size: 500000
      policy_kwargs: {net_arch: [64, 64], activation_fn: nn.ReLU}
    defender: *paper_team

# Tuned (the defenders' configuration of zoo_configs/maddpg.yml's DefenseAttack-* blocks, used by both teams): one
# gradient step every env step at lr 1e-3, and the game's options +2 per capture / -2 per hit, t/T in the
# observation, attackers by threat with active flags. With learned attackers the options act as follows: the event
# bonus is added to the defenders' rewards only (attackers keep eq. 6, -|p|); `attacker_order: threat` reorders the
# attacker blocks of the defenders' observations only (an attacker sees its peers in index order, Appendix A);
# `status_in_obs` gives every agent one active flag per attacker (index order for attackers, threat order for
# defenders); `time_in_obs` is for all. n_timesteps gives the defenders the copy-steps of the Table 2 tuned run
# (1M defender agent-steps): 1e6 / M x (N + M). buffer_size 5e5 per team (the opponents' part doubles it).
# `deterministic_action: argmax` (both teams, as the DefenseAttack-* blocks of maddpg.yml): predict(deterministic=True)
# and the evaluations play the argmax one-hot of the actor's logits instead of their softmax; training is identical.
# Table 3's paper rows take these blocks too (with Table 1's values as -params), so they evaluate with argmax as well.
DefenseAttackTeams-2v2-v0: &teams_tuned
  n_envs: 16
  n_timesteps: !!float 2e6
  env_kwargs: {event_bonus: 2.0, time_in_obs: true, attacker_order: threat, status_in_obs: true}
  teams:
    attacker: &tuned_team
      algo: maddpg
      policy: MlpPolicy
      learning_rate: !!float 1e-3
      gamma: 0.95
      batch_size: 1024
      tau: 0.01
      train_freq: 1
      learning_starts: 20000
      buffer_size: 500000
      policy_kwargs: {net_arch: [64, 64], activation_fn: nn.ReLU, deterministic_action: argmax}
    defender: *tuned_team
DefenseAttackTeams-3v2-v0:
  <<: *teams_tuned
  n_timesteps: !!float 2.5e6
DefenseAttackTeams-5v3-v0:
  <<: *teams_tuned
  n_timesteps: !!float 2.67e6
DefenseAttackTeams-6v4-v0:
  <<: *teams_tuned
  n_timesteps: !!float 2.5e6
