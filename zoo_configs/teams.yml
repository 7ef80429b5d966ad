# Team training (seed 002, Table 3; `train.py --algo teams --env <id>`): one model per team, `teams.<team>.algo` plus
# that algorithm's keys. n_timesteps counts agent-steps of the shared env; a team's own counts are its agent-steps.
# Other team keys (sb3_marl/teams/schema.py): init_actor_from, init_critic, clone_policy, clone_steps,
# clone_gradient_steps, scripted_policy, scripted_copies, frozen.

# The paper's configuration: MADDPG against MADDPG with Table 1's values (as maddpg.yml's default block).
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

# Tuned: both teams take the defenders' configuration of maddpg.yml's DefenseAttack-* blocks; n_timesteps gives the
# defenders Table 2's 1M agent-steps (1e6 / M x (N + M)).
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
