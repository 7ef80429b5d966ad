"""
Story 2: load a saved multi-agent policy and act with it, one agent at a time (decentralized execution).

Training with parameter sharing pools the agents' experience, but the policy itself is a function of one agent's
observation. So at execution time every agent can run its own copy of the network on what it alone observes, with
no access to the other agents: ``model.predict(obs_of_agent_i)``. This script checks that those per-agent decisions
are exactly what the batched call over all slots (``model.predict(obs)``, used during training) returns.

The zip alone is enough to rebuild the env: ``sb3_marl.saving.read_metadata`` gives the env id, the env kwargs and
the VecEnv options it was trained with, and ``sb3_marl.saving.make_env_for`` builds that env again.

Run: ``python examples/load_and_act.py --model examples_output/ppo_simple_spread.zip``
(without ``--model``, a tiny model is trained first with ``train_ppo_spread.py``, 3072 agent-steps; it acts poorly,
but it acts). It prints a line as each step starts.

Time with ``--model``: 38 s measured on 2 cores loaded by about 9 other processes (7 s of CPU time, about its time
with nothing else running), most of it importing torch and SB3.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any

import numpy as np

from sb3_marl.saving import load, make_env_for, read_metadata


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0], allow_abbrev=False)
    parser.add_argument("--model", type=Path, default=None, help="zip saved by sb3_marl.saving.save_model")
    parser.add_argument("--out", type=Path, default=Path("examples_output"), help="folder for the tiny model (no --model)")
    parser.add_argument("--train-timesteps", type=int, default=3072, help="budget of the tiny model (no --model)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episode")
    parser.add_argument("--show-steps", type=int, default=5, help="steps whose actions are printed")
    return parser.parse_args(argv)


def train_tiny_model(out: Path, timesteps: int) -> Path:
    """Train a small model with story 1 (examples/ is not a package: import the sibling script by its path)."""
    print(f"no --model: training a tiny model first ({timesteps} agent-steps with train_ppo_spread.py)", flush=True)
    spec = importlib.util.spec_from_file_location("train_ppo_spread", Path(__file__).with_name("train_ppo_spread.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(["--timesteps", str(timesteps), "--eval-episodes", "4", "--out", str(out)])
    return Path(result["model_path"])


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    path = args.model if args.model is not None else train_tiny_model(args.out, args.train_timesteps)

    # 1. Rebuild the scenario from the zip's metadata; one copy of the env is enough to watch one episode.
    metadata = read_metadata(path)
    if metadata is None or metadata.get("env_id") is None:
        raise SystemExit(f"{path} records no env id (saved by plain SB3, or trained on a custom env factory)")
    venv = make_env_for(metadata, n_envs=1, seed=args.seed)
    layout = venv.layout
    print(f"{path}: {metadata['algo']} trained {metadata.get('num_timesteps')} steps on {metadata['env_id']}")
    print(f"env kwargs {metadata['env_kwargs']}, VecEnv options {metadata['vec_env_kwargs']}, agents {list(layout.agents)}")

    print(f"loading {path} and playing one episode, each agent deciding from its own observation ...", flush=True)
    # 2. Load. sb3_marl.saving.load reads the algorithm from the metadata and checks the env has the trained
    #    agent count and spaces (ScenarioMismatchError otherwise), before SB3 loads the weights.
    model = load(path, env=venv, device="cpu")

    # 3. One episode of copy 0. Slot layout.slot(0, agent) holds that agent's observation row.
    obs = venv.reset()
    slots = [layout.slot(0, agent) for agent in layout.agents]
    returns = np.zeros(layout.n_agents)
    own_actions: list[list[int]] = []  # per step, each agent's action decided from its own row
    batched_actions: list[list[int]] = []  # per step, the same agents' actions from the batched call
    episode: dict[str, Any] | None = None
    print("step  " + "  ".join(f"{agent:>8}" for agent in layout.agents))
    while episode is None:
        # Decentralized: each agent decides from its own observation only (one unbatched row in, one action out).
        own = [model.predict(obs[slot], deterministic=True)[0] for slot in slots]
        # Batched: the call used during training, every slot at once.
        batched, _ = model.predict(obs, deterministic=True)
        own_actions.append([int(a) for a in own])
        batched_actions.append([int(a) for a in batched[slots]])
        assert own_actions[-1] == batched_actions[-1], f"per-agent {own_actions[-1]} != batched {batched_actions[-1]}"
        if len(own_actions) <= args.show_steps:
            print(f"{len(own_actions):>4}  " + "  ".join(f"{a:>8}" for a in own_actions[-1]))
        obs, rewards, _, infos = venv.step(batched)
        returns += rewards[slots]
        episode = infos[slots[0]].get("episode")  # set on the copy's first slot when its episode ends
    print(f"  ... {len(own_actions)} steps, every per-agent action equal to the batched one")

    # 4. The episode's return as the VecEnv reports it (mean over agents) and as summed here agent by agent.
    print("returns per agent: " + ", ".join(f"{agent} {r:.2f}" for agent, r in zip(layout.agents, returns, strict=True)))
    print(f"episode return (mean over agents): {episode['r']:.2f}, length {episode['l']}")
    venv.close()
    return {
        "model_path": str(path),
        "agents": list(layout.agents),
        "own_actions": own_actions,
        "batched_actions": batched_actions,
        "agent_returns": [float(r) for r in returns],
        "episode_return": float(episode["r"]),
        "episode_length": int(episode["l"]),
        "per_agent_matches_batched": own_actions == batched_actions,
    }


if __name__ == "__main__":
    main()
