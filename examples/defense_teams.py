"""
Story: learned attackers against learned defenders (seed 002, Table 3), both teams learning in one run.

1. Build the native VecEnv of ``DefenseAttackTeams-2v2-v0`` (attackers are agents too: ``attacker_0..1`` first).
2. ``TeamTrainer``: a MADDPG model per team, each acting on and learning from its own team's slots; each centralized
   critic sees both teams' observations and actions (SPEC B12). The models take turns, one env step at a time.
3. Save one zip per team (``..._attacker.zip``, ``..._defender.zip``); each loads alone with ``sb3_marl.load``.
4. Play the learned attackers against greedy-intercept defenders, and the learned defenders against rule attackers
   (MHR / MSR / MAR), as ``python -m sb3_marl.evaluate --attacker ZIP --defender greedy`` does.

Run: ``python examples/defense_teams.py [--timesteps 200000] [--out examples_output]``. The default budget is a smoke
run; ``train.py --algo teams --env DefenseAttackTeams-2v2-v0`` trains with ``zoo_configs/teams.yml``. It prints a line
as each step starts and each pairing's result as it ends.

Time of the default budget: 195 s measured on 2 cores loaded by about 9 other processes (55 s of CPU time on torch's
two threads, at most its time with nothing else running).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from sb3_marl import make_vec_env
from sb3_marl.maddpg import MADDPG
from sb3_marl.saving import load
from sb3_marl.team_evaluation import evaluate_pairing
from sb3_marl.teams import TeamModelSpec, TeamTrainer

ENV_ID = "DefenseAttackTeams-2v2-v0"
#: The observation options of the tuned configuration (the event bonus is for defenders only; attackers keep eq. 6).
GAME = {"time_in_obs": True, "attacker_order": "threat", "status_in_obs": True, "event_bonus": 2.0}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description="Train attackers and defenders together, then play other pairings.")
    parser.add_argument("--timesteps", type=int, default=20_000, help="agent-steps of the shared env (all 4 agents)")
    parser.add_argument("--episodes", type=int, default=100, help="evaluation episodes per pairing")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("examples_output"))
    args = parser.parse_args(argv)

    env = make_vec_env(ENV_ID, n_envs=4, seed=args.seed, env_kwargs=GAME)
    team = {"learning_rate": 1e-3, "batch_size": 256, "train_freq": 1, "learning_starts": 1000, "buffer_size": 100_000}
    trainer = TeamTrainer(
        env, {"attacker": TeamModelSpec(MADDPG, team), "defender": TeamModelSpec(MADDPG, team)}, seed=args.seed
    )
    print(f"training attackers and defenders (MADDPG each) for {args.timesteps} agent-steps ...", flush=True)
    trainer.learn(args.timesteps)
    zips = trainer.save(args.out, ENV_ID)
    trainer.close()
    for name, path in zips.items():
        model = load(path)  # alone, without an env
        print(f"{name}: {path} ({type(model).__name__}, critic sees {model.n_opponents} opponents)")  # type: ignore[attr-defined]

    print(f"playing three pairings of {args.episodes} episodes each ...", flush=True)
    pairings: dict[str, tuple[str | Path, str | Path]] = {
        "learned_vs_greedy": (zips["attacker"], "greedy"),
        "rule_vs_learned": ("rule", zips["defender"]),
        "learned_vs_learned": (zips["attacker"], zips["defender"]),
    }
    played: dict[str, dict[str, Any]] = {}
    for name, (attacker, defender) in pairings.items():
        summary = played[name] = evaluate_pairing(ENV_ID, attacker, defender, n_episodes=args.episodes)
        print(
            f"{name:>20}: MHR {100 * summary['MHR']:.1f}%  MSR {100 * summary['MSR']:.1f}%  MAR {summary['MAR']:.1f}",
            flush=True,
        )
    return {"zips": zips, **played}


if __name__ == "__main__":
    main()
