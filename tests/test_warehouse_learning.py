"""
A short learning run on the warehouse improves over random (issue 19's slow check): MAPPO with the zoo block (the
geodesic options, -1 per contact step) for 100k agent-steps (800 episodes of 5 AGVs), scored on the same 50
deterministic episodes as the random policy, in one process. Run with ``pytest -m slow tests/test_warehouse_learning.py``
(about a minute on a quiet 2-core machine).
"""

from __future__ import annotations

from pathlib import Path

import pytest

import envs  # noqa: F401  (registers the ids)
from sb3_marl.cli.train import main as train_main
from sb3_marl.evaluation import evaluate_episodes, model_policy, random_policy
from sb3_marl.saving import load
from sb3_marl.vec_env import make_vec_env

ENV_ID = "Warehouse-Small-5-v0"
EPISODES, SEED = 50, 10000


@pytest.mark.slow
def test_a_short_mappo_run_improves_over_random(tmp_path: Path) -> None:
    train_main(["--algo", "mappo", "--env", ENV_ID, "-n", "100000", "--seed", "3", "-f", str(tmp_path)])
    model = load(tmp_path / "mappo" / f"{ENV_ID}_1" / f"{ENV_ID}.zip", device="cpu", algo="mappo")
    kwargs = {"geodesic_obs": True, "geodesic_shaping": True, "shaping_gamma": 0.95, "collision_penalty": 1.0}
    scores = {}
    for name in ("random", "mappo"):
        env = make_vec_env(ENV_ID, n_envs=10, seed=SEED, env_kwargs=kwargs)
        env.action_space.seed(SEED)
        policy = random_policy(env) if name == "random" else model_policy(model)
        scores[name] = evaluate_episodes(policy, env, n_eval_episodes=EPISODES, seed=SEED).summary()
        env.close()
    print({name: {k: round(v[k], 3) for k in ("D_ep", "arrival_rate")} for name, v in scores.items()})
    # Random wanders at D_ep ~27; 800 episodes of training bring it to about half of that.
    assert scores["mappo"]["D_ep"] < 0.6 * scores["random"]["D_ep"], scores
    assert scores["mappo"]["arrival_rate"] > scores["random"]["arrival_rate"] + 0.2, scores
