"""
Story 3: is the trained policy better than chance? Evaluate it against a random baseline on the same seeded episodes.

``sb3_marl.evaluation.evaluate_episodes`` counts one episode per env copy (SB3's ``evaluate_policy`` would count one
per agent slot) and scores it with the mean over the copy's agents of their returns. Both policies run the same
number of episodes from the same seed, so they start from the same initial states; a Welch t-test
(``scipy.stats.ttest_ind(equal_var=False)``, no equal-variance assumption) then says whether the difference of the
mean returns is larger than episode-to-episode noise.

Run: ``python examples/evaluate_policy.py --model examples_output/ppo_simple_spread.zip [--episodes 40]``
(without ``--model``, a small model is trained first with ``train_ppo_spread.py``, 30000 agent-steps). It prints a
line as each step starts.

Time with ``--model``: 74 s measured on 2 cores loaded by about 9 other processes (16 s of CPU time, about its time
with nothing else running).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
from pathlib import Path
from typing import Any

from scipy import stats

from sb3_marl.evaluation import evaluate_episodes, random_policy
from sb3_marl.saving import load, make_env_for, read_metadata


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0], allow_abbrev=False)
    parser.add_argument("--model", type=Path, default=None, help="zip saved by sb3_marl.saving.save_model")
    parser.add_argument("--episodes", type=int, default=40, help="episodes per policy")
    parser.add_argument("--n-envs", type=int, default=4, help="env copies the episodes are spread over")
    parser.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes")
    parser.add_argument(
        "--out", type=Path, default=Path("examples_output"), help="folder for the model trained without --model"
    )
    parser.add_argument("--train-timesteps", type=int, default=30_000, help="budget of the model trained without --model")
    return parser.parse_args(argv)


def train_model(out: Path, timesteps: int) -> Path:
    """Train a model with story 1 (examples/ is not a package: import the sibling script by its path)."""
    print(f"no --model: training one first ({timesteps} agent-steps with train_ppo_spread.py)", flush=True)
    spec = importlib.util.spec_from_file_location("train_ppo_spread", Path(__file__).with_name("train_ppo_spread.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.main(["--timesteps", str(timesteps), "--eval-episodes", "4", "--out", str(out)])
    return Path(result["model_path"])


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    path = args.model if args.model is not None else train_model(args.out, args.train_timesteps)

    # 1. The env the model was trained on, rebuilt from the zip's metadata, with as many copies as we like:
    #    the policy is per agent, so the number of copies is free.
    metadata = read_metadata(path)
    if metadata is None or metadata.get("env_id") is None:
        raise SystemExit(f"{path} records no env id (saved by plain SB3, or trained on a custom env factory)")
    env = make_env_for(metadata, n_envs=args.n_envs)
    model = load(path, env=env, device="cpu")
    print(f"{path}: {metadata['algo']} on {metadata['env_id']} {metadata['env_kwargs']}")
    print(
        f"evaluating the trained and a random policy on {args.episodes} episodes each ({args.n_envs} copies) ...", flush=True
    )

    # 2. The same seeded episodes for both policies: seed= reseeds the copies (copy k gets seed + k) before the first
    #    reset, and the random policy's action sampling is seeded too, so every number below is reproducible.
    trained = evaluate_episodes(model, env, n_eval_episodes=args.episodes, deterministic=True, seed=args.seed)
    env.action_space.seed(args.seed)
    baseline = evaluate_episodes(random_policy(env), env, n_eval_episodes=args.episodes, seed=args.seed)
    env.close()

    # 3. A small table: mean +- std of the per-agent return, and the episode length.
    rows = {"trained": trained.summary(), "random": baseline.summary()}
    print(f"{'policy':<10} {'episodes':>8} {'return (mean +- std)':>22} {'length':>8}")
    for name, s in rows.items():
        spread = f"{s['mean_return']:.2f} +- {s['std_return']:.2f}"
        print(f"{name:<10} {int(s['episodes']):>8} {spread:>22} {s['mean_length']:>8.1f}")

    # 4. Welch's t-test of the two samples of episode returns (two-sided).
    test = stats.ttest_ind(trained.returns, baseline.returns, equal_var=False)
    t_statistic, p_value = float(test.statistic), float(test.pvalue)
    difference = rows["trained"]["mean_return"] - rows["random"]["mean_return"]
    verdict = "significant at 5%" if p_value < 0.05 else "not significant at 5%"
    if math.isnan(p_value):
        verdict = "undefined (no variance)"
    print(f"difference {difference:+.2f}, Welch t = {t_statistic:.2f}, p = {p_value:.3g} ({verdict})")
    return {
        "model_path": str(path),
        "seed": args.seed,
        "trained": rows["trained"],
        "random": rows["random"],
        "trained_returns": list(trained.returns),
        "random_returns": list(baseline.returns),
        "difference": difference,
        "t_statistic": t_statistic,
        "p_value": p_value,
    }


if __name__ == "__main__":
    main()
