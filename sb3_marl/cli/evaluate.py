"""``python -m sb3_marl.evaluate``: evaluate a policy (random, scripted or a saved zip) over many copy episodes."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from tqdm.auto import tqdm

from sb3_marl.cli.args import add_env_arguments, add_unsafe_load_argument, check_names, fail
from sb3_marl.evaluation import (
    ReferencePolicy,
    env_summary,
    evaluate_episodes,
    random_policy,
    reference_policy,
    seed_evaluation,
)
from sb3_marl.pretrained import pretrained_run
from sb3_marl.registry import TEAMS_ALGO, UnknownAlgoError
from sb3_marl.run_loading import LOAD_ERRORS, describe_load_error, env_for_model, find_model
from sb3_marl.saving import load
from sb3_marl.team_evaluation import add_pairing_arguments, evaluate_pairing, find_team_run
from sb3_marl.vec_env import make_vec_env

#: ``--policy`` naming the trained policy shipped with the package.
PRETRAINED = "pretrained"


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser"""
    p = argparse.ArgumentParser(prog="python -m sb3_marl.evaluate", description="Evaluate a multi-agent policy.")
    add_env_arguments(p)
    p.add_argument(
        "--policy",
        type=str,
        default=None,
        help="random, an env's scripted policy (e.g. greedy), pretrained (the shipped policy of --algo on --env; on a "
        "DefenseAttackTeams id the shipped attacker and defender team pair) or a saved .zip (default: latest run of "
        "--algo in -f)",
    )
    p.add_argument(
        "--algo",
        type=str,
        default=None,
        help="with -f: the algorithm of the run to evaluate (default: ppo; teams: the attacker and defender zips of a "
        "team run, logs/teams/<env>_<N>); with --policy pretrained: the one shipped (teams: the team pair)",
    )
    p.add_argument("-f", "--folder", type=str, default="logs", help="log folder to take the latest run from")
    p.add_argument("-n", "--n-episodes", type=int, default=100, help="episodes (per env copy episodes)")
    p.add_argument("--n-envs", type=int, default=0, help="env copies run side by side (0: min(episodes, 50))")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed: env copy k is seeded seed + k")
    p.add_argument("--stochastic", action="store_true", default=False, help="sample actions instead of the mode")
    p.add_argument("--device", type=str, default="cpu", help="torch device")
    p.add_argument("--json", action="store_true", default=False, help="print only one JSON object on stdout")
    p.add_argument("--no-progress", action="store_true", default=False, help="no progress bar (on stderr)")
    add_pairing_arguments(p)
    add_unsafe_load_argument(p)
    return p


def is_model_path(policy: str) -> bool:
    """:return: whether ``--policy`` names a file (a ``.zip`` or a path) rather than a scripted policy"""
    return policy.endswith(".zip") or "/" in policy or "\\" in policy


def evaluate(
    env_id: str,
    policy: str | Path | None = None,
    n_episodes: int = 100,
    n_envs: int = 0,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    device: str = "cpu",
    folder: str = "logs",
    algo: str | None = None,
    attacker: str | Path | None = None,
    defender: str | Path | None = None,
    deterministic_action: str | None = None,
    unsafe_load: bool = False,
    on_episode: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """
    Evaluate a policy on ``n_episodes`` copy episodes of ``seed`` (env copy ``k`` seeded ``seed + k``): the same
    seed gives the same episodes for scripted and saved policies alike, whatever seed a zip was trained with.
    A zip is run on its run's VecNormalize statistics when it has them (frozen).

    :param env_id: env id
    :param policy: ``random``, a scripted policy of the env (e.g. ``greedy``), ``pretrained`` (the policy shipped for
        ``algo`` on ``env_id``, :mod:`sb3_marl.pretrained`; a shipped team pair plays as ``attacker`` and ``defender``)
        or a zip (default: the latest run of ``algo`` in ``folder``; ``algo="teams"``: its team zips, as a pairing)
    :param n_episodes: copy episodes (positive)
    :param n_envs: env copies run side by side (0: ``min(n_episodes, 50)``)
    :param seed: evaluation seed
    :param env_kwargs: env kwargs over the zip's
    :param deterministic: act with the mode (models)
    :param device: torch device
    :param folder: log folder (without ``policy``)
    :param algo: the algorithm of the run in ``folder`` (default: ``ppo``) or of the ``pretrained`` policy (default:
        the only one shipped for ``env_id``); ``teams``: a team run or pair
    :param attacker: defense game: ``rule``, ``rule_dynamics``, ``evasive`` or an attacker zip (a pairing)
    :param defender: defense game: ``random``, ``greedy`` or a defender zip (a pairing)
    :param deterministic_action: (pairings) MADDPG zips act with this deterministic action
    :param unsafe_load: load zips with SB3's pickle-based loader
    :param on_episode: called with the episodes done (e.g. :class:`EpisodeProgress`)
    :return: the summary (``env``, ``policy`` or ``attacker`` / ``defender`` (pairings and team pairs), ``seed``,
        ``episodes``, the means)
    :raises ValueError: for a bad count, an unknown policy, a zip that is refused or does not fit the env
    :raises FileNotFoundError: for a missing zip or run, or no shipped policy (:class:`PretrainedNotFoundError`)
    """
    if n_episodes < 1:
        raise ValueError(f"-n/--n-episodes must be a positive number of episodes, got {n_episodes}")
    if n_envs < 0:
        raise ValueError(f"--n-envs must be positive (or 0: min(episodes, 50)), got {n_envs}")
    if attacker is None and defender is None:
        teams = _team_pair(env_id, policy, algo, folder)
        if teams is not None:  # a team pair: its attacker and defender zips, as the pairing of those two
            attacker, defender = teams.get("attacker"), teams.get("defender")
            if attacker is None or defender is None:
                raise ValueError(f"a team pair plays attacker and defender zips; {env_id}'s has {', '.join(teams)}")
    if attacker is not None or defender is not None:  # the defense game: any attacker x defender pairing
        return evaluate_pairing(
            env_id,
            attacker or "rule",
            defender or "greedy",
            n_episodes=n_episodes,
            n_envs=n_envs,
            seed=seed,
            env_kwargs=env_kwargs,
            deterministic=deterministic,
            device=device,
            deterministic_action=deterministic_action,
            on_episode=on_episode,
        )
    env: VecEnv
    n_envs = n_envs or min(n_episodes, 50)
    kwargs = dict(env_kwargs) if env_kwargs is not None else None
    if policy == PRETRAINED:
        policy = pretrained_run(algo, env_id).model
    if policy is not None and not is_model_path(str(policy)):
        env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=kwargs)
        try:
            act: Any = random_policy(env) if policy == "random" else reference_policy(env, str(policy))
        except ValueError:
            env.close()
            raise
        name = str(policy)
    else:
        path = Path(policy) if policy is not None else find_model(folder, algo or "ppo", env_id)
        env = env_for_model(path, env_id, n_envs=n_envs, env_kwargs=kwargs, seed=seed, normalize=True, unsafe=unsafe_load)
        try:
            act = load(path, env=env, device=device, algo=None if policy is not None else algo or "ppo", unsafe=unsafe_load)
        except BaseException:
            env.close()
            raise
        name = str(path)
    try:
        seed_evaluation(env, seed)  # after the load: SB3's load reseeds everything with the model's training seed
        result = evaluate_episodes(act, env, n_eval_episodes=n_episodes, deterministic=deterministic, on_episode=on_episode)
    finally:
        env.close()
    summary: dict[str, Any] = {"env": env_id, "policy": name, "seed": seed, **result.summary()}
    summary.update(env_summary(env_id, result.metrics))  # e.g. the odor env's SR, ASS, ASS_all, efficiency
    if isinstance(act, ReferencePolicy):  # e.g. a planner's sum of costs and its lower bound
        summary.update(act.summary())
    capture_steps = [s for m in result.metrics for s in m.get("capture_steps", [])]
    if capture_steps:  # the capture-time distribution (defense game)
        for q in (10, 50, 90):
            summary[f"capture_step_p{q}"] = float(np.percentile(capture_steps, q))
    return summary


def _team_pair(env_id: str, policy: str | Path | None, algo: str | None, folder: str) -> dict[str, Path] | None:
    """:return: team -> zip of the shipped team pair (``pretrained``) or of the latest team run in ``folder``
    (``algo="teams"``, no ``policy``); ``None`` for a policy of every agent"""
    if policy == PRETRAINED:
        run = pretrained_run(algo, env_id)
        return run.teams if run.model is None else None
    if algo == TEAMS_ALGO:
        if policy is not None:
            raise ValueError(
                f"--algo {TEAMS_ALGO} evaluates a team run's zips (-f) or the shipped pair (--policy {PRETRAINED}), not "
                f"--policy {policy}: pass --attacker ZIP --defender ZIP to pair zips"
            )
        return find_team_run(folder, env_id)
    return None


def run(args: argparse.Namespace, on_episode: Callable[[int], None] | None = None) -> dict[str, Any]:
    """:return: the summary of the evaluation the parsed arguments ask for (:func:`evaluate`)"""
    return evaluate(
        args.env,
        args.policy,
        n_episodes=args.n_episodes,
        n_envs=args.n_envs,
        seed=args.seed,
        env_kwargs=args.env_kwargs,
        deterministic=not args.stochastic,
        device=args.device,
        folder=args.folder,
        algo=args.algo,
        attacker=args.attacker,
        defender=args.defender,
        deterministic_action=args.deterministic_action,
        unsafe_load=args.unsafe_load,
        on_episode=on_episode,
    )


class EpisodeProgress:
    """
    A progress bar of evaluated episodes on stderr, shown once the evaluation starts (so that an input refused while
    loading leaves stderr to its one error line).

    :param total: episodes to run
    :param disable: show nothing
    """

    def __init__(self, total: int, disable: bool = False) -> None:
        self.total = total
        self.disable = disable
        self.bar: Any = None

    def __call__(self, done: int) -> None:
        """:param done: episodes done so far"""
        if self.disable:
            return
        if self.bar is None:
            self.bar = tqdm(total=self.total, desc="evaluate", unit="episode", file=sys.stderr, mininterval=1.0)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        """End the bar (with a newline)."""
        if self.bar is not None:
            self.bar.close()


def main(argv: Sequence[str] | None = None) -> None:
    """
    Progress goes to stderr; stdout gets the summary table, or with ``--json`` one JSON object and nothing else.

    :param argv: arguments (default: ``sys.argv[1:]``)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.n_episodes < 1:
        fail(parser, f"-n/--n-episodes must be a positive number of episodes, got {args.n_episodes}")
    if args.n_envs < 0:
        fail(parser, f"--n-envs must be positive (or 0: min(episodes, 50)), got {args.n_envs}")
    pairing = args.attacker is not None or args.defender is not None
    check_names(parser, args, check_algo=args.algo not in (None, TEAMS_ALGO) and not pairing)
    progress = EpisodeProgress(args.n_episodes, disable=args.no_progress)
    try:
        summary = run(args, on_episode=progress)
    except (UnknownAlgoError, *LOAD_ERRORS) as err:
        fail(parser, describe_load_error(err))
    finally:
        progress.close()
    if args.json:
        print(json.dumps(summary, sort_keys=True))
        return
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        shown = f"{value:.4f}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {shown}")


if __name__ == "__main__":
    main()
