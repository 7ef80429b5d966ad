"""
Playing any pairing of attackers and defenders in the defense game (seed 002, Tables 2-3, cross-play).

An attacker is ``rule`` (the env's scripted attackers, the ``DefenseAttack-<N>v<M>-v0`` id), ``rule_dynamics`` (the
same heading, straight at the zone at full thrust, played as agents of ``DefenseAttackTeams-<N>v<M>-v0``: through the
learned attackers' force dynamics instead of the kinematic rule motion) or a zip of a learned attacker team (then the
game is ``DefenseAttackTeams-<N>v<M>-v0``, where attackers are agents). A defender is
``random``, ``greedy`` (greedy-intercept) or a zip, trained against rule attackers or against learned ones: the
defenders' observation has the same layout in both games (Appendix A), so a defender zip plays either. Every model
acts only on its own team's slots: :class:`PairingPolicy` gives each side the observations of its own slots.

The env options (``event_bonus``, ``time_in_obs``, ``attacker_order``, ``status_in_obs``, ``action_type``) are taken
from the zips (the defender's first), then from ``env_kwargs``; the metrics (MAR, MHR, MSR) are the unshaped game's.
"""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from huggingface_sb3 import EnvironmentName
from rl_zoo3.utils import get_latest_run_id
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_marl.common.joint_actor import JointActorModel
from sb3_marl.evaluation import evaluate_episodes, reference_policy, seed_evaluation
from sb3_marl.pretrained import team_zips
from sb3_marl.registry import TEAMS_ALGO
from sb3_marl.saving import ScenarioMismatchError, load, read_model_metadata
from sb3_marl.vec_env import MultiAgentVecEnv, make_vec_env

#: The attacker choice that plays the rule heading as agents of the learned-attacker game.
RULE_DYNAMICS = "rule_dynamics"
#: The scripted attackers that deflect away from nearby defenders (``envs/defense_attack/policies.py``), agents of the
#: learned-attacker game as ``rule_dynamics``.
EVASIVE = "evasive"
ATTACKER_CHOICES = ("rule", RULE_DYNAMICS, EVASIVE)
DEFENDER_CHOICES = ("random", "greedy")
_DEFENSE_ID = re.compile(r"^DefenseAttack(?:Teams)?-(\d+)v(\d+)-v0$")
#: Kwargs that the id sets (never taken over from a zip).
_ID_KWARGS = ("n_attackers", "n_defenders", "attacker_policy")


def add_pairing_arguments(parser: argparse.ArgumentParser) -> None:
    """``--attacker rule|PATH.zip`` and ``--defender random|greedy|PATH.zip`` (``enjoy.py``, ``sb3_marl.evaluate``)."""
    parser.add_argument(
        "--attacker",
        default=None,
        help="defense game: rule (scripted, DefenseAttack id), rule_dynamics (the rule heading through the learned "
        "attackers' dynamics, DefenseAttackTeams id), evasive (scripted, deflected away from nearby defenders, "
        "DefenseAttackTeams id) or a learned attacker .zip (DefenseAttackTeams id)",
    )
    parser.add_argument("--defender", default=None, help="defense game: random, greedy (greedy-intercept) or a defender .zip")
    parser.add_argument(
        "--deterministic-action",
        choices=("softmax", "argmax"),
        default=None,
        help="defense game: every MADDPG zip of the pairing acts with this deterministic action instead of its own "
        "(policy_kwargs.deterministic_action); compare pairings with the same defenders' action",
    )


def scenario_of(env_id: str) -> str:
    """
    :param env_id: ``DefenseAttack-<N>v<M>-v0`` or ``DefenseAttackTeams-<N>v<M>-v0``
    :return: ``<N>v<M>``
    :raises ValueError: for another id
    """
    match = _DEFENSE_ID.match(env_id)
    if match is None:
        raise ValueError(
            f"--attacker/--defender pairings play the defense game: DefenseAttack[Teams]-<N>v<M>-v0, got {env_id!r}"
        )
    return f"{match.group(1)}v{match.group(2)}"


def rule_env_id(scenario: str) -> str:
    """:return: the id with rule attackers"""
    return f"DefenseAttack-{scenario}-v0"


def teams_env_id(scenario: str) -> str:
    """:return: the id with learned attackers"""
    return f"DefenseAttackTeams-{scenario}-v0"


def find_team_run(folder: str | Path, env_id: str, exp_id: int = 0) -> dict[str, Path]:
    """
    :param folder: log folder (``-f``)
    :param env_id: env id of the team run (``DefenseAttackTeams-5v3-v0``)
    :param exp_id: run number (0: the latest)
    :return: team -> zip of the run ``<folder>/teams/<env name>_<run>`` (``train.py --algo teams``)
    :raises FileNotFoundError: when there is no such run, or it has no team zip
    """
    name = EnvironmentName(env_id)
    log_path = os.path.join(folder, TEAMS_ALGO)
    if exp_id == 0:
        exp_id = get_latest_run_id(log_path, name)
        if exp_id == 0:
            raise FileNotFoundError(
                f"no run of {TEAMS_ALGO} on {env_id} under {log_path} (train first: python train.py --algo {TEAMS_ALGO} ...)"
            )
    run_dir = Path(log_path) / f"{name}_{exp_id}"
    zips = team_zips(run_dir, str(name))
    if not zips:
        raise FileNotFoundError(f"no team zip ({name}_<team>.zip) in {run_dir}")
    return zips


def _is_zip(side: Any) -> bool:
    return isinstance(side, str | Path) and str(side).endswith(".zip")


def _zip_kwargs(path: str | Path) -> dict[str, Any]:
    metadata = read_model_metadata(path) or {}
    return {k: v for k, v in (metadata.get("env_kwargs") or {}).items() if k not in _ID_KWARGS and k != "render_mode"}


class PairingPolicy:
    """
    A policy function of :func:`~sb3_marl.evaluation.evaluate_episodes` that lets each team's policy act on its own
    slots only.

    :param env: the multi-agent VecEnv (its ``layout`` names the team of every slot)
    :param sides: team -> an SB3 model (acts on that team's observations), ``"random"``, or a scripted policy name
        of the env (e.g. ``"greedy"``, whose actions are taken on that team's slots only)
    :param deterministic: models act deterministically
    """

    def __init__(self, env: MultiAgentVecEnv, sides: Mapping[str, Any], deterministic: bool = True) -> None:
        layout = env.layout
        self.env = env
        self.slots = {team: layout.team_slots(team) for team in layout.team_names}
        unknown = sorted(set(sides) - set(self.slots))
        if unknown or set(sides) != set(self.slots):
            raise ValueError(f"PairingPolicy needs one policy per team {sorted(self.slots)}, got {sorted(sides)}")
        self.deterministic = deterministic
        self.sides: dict[str, Any] = {}
        for team, side in sides.items():
            if isinstance(side, str) and side != "random":
                side = reference_policy(env, side)
            self.sides[team] = side
        #: observations each model received, per team (for checks; kept only when ``record`` is set)
        self.record = False
        self.seen: dict[str, list[np.ndarray]] = {team: [] for team in self.slots}

    def __call__(
        self, obs: np.ndarray, state: Any, episode_start: np.ndarray, env: VecEnv | None = None
    ) -> tuple[np.ndarray, Any]:
        actions: np.ndarray | None = None
        for team, side in self.sides.items():
            slots = self.slots[team]
            if isinstance(side, BaseAlgorithm):
                if self.record:
                    self.seen[team].append(obs[slots].copy())
                part, _ = side.predict(obs[slots], deterministic=self.deterministic)
            elif side == "random":
                part = np.stack([self.env.action_space.sample() for _ in slots])
            else:  # a scripted policy over every slot: keep its actions for this team's slots
                part = side(obs, None, episode_start, env)[0][slots]
            part = np.asarray(part)
            if actions is None:
                actions = np.zeros((self.env.num_envs, *part.shape[1:]), dtype=part.dtype)
            actions[slots] = part
        assert actions is not None
        return actions, None


@dataclass
class Pairing:
    """
    :param env: the env the pairing plays in
    :param policy: the policy function of every slot
    :param env_id: its id
    :param names: team -> what plays it (``rule``, ``greedy``, a zip path, ...)
    """

    env: MultiAgentVecEnv
    policy: Any
    env_id: str
    names: dict[str, str]


def build_pairing(
    env_id: str,
    attacker: str | Path = "rule",
    defender: str | Path = "greedy",
    n_envs: int = 1,
    seed: int | None = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    device: str = "cpu",
    render_mode: str | None = None,
    deterministic_action: str | Mapping[str, str] | None = None,
) -> Pairing:
    """
    :param env_id: any defense id of the scenario (``DefenseAttack-5v3-v0`` or ``DefenseAttackTeams-5v3-v0``)
    :param attacker: ``rule``, ``rule_dynamics``, ``evasive`` or a learned attacker zip
    :param defender: ``random``, ``greedy`` or a defender zip
    :param n_envs: env copies
    :param seed: base seed of the copies
    :param env_kwargs: env options over the zips' ones
    :param deterministic: models act deterministically
    :param device: torch device of the models
    :param render_mode: ``rgb_array`` or ``human``
    :param deterministic_action: MADDPG zips act with this deterministic action (``softmax`` / ``argmax``) instead of
        their own (it does not change training; as ``reevaluate``); a mapping ``team -> action`` sets it for those
        teams only (e.g. ``{"defender": "argmax"}``); ``None``: each zip's own
    :return: the env and the policy
    :raises ValueError: on an unknown choice, a zip of the wrong team or scenario, or a file that is not a zip
    :raises FileNotFoundError: for a missing zip
    """
    scenario = scenario_of(env_id)
    actions = _team_actions(deterministic_action)
    if not _is_zip(attacker) and attacker not in ATTACKER_CHOICES:
        raise ValueError(f"--attacker must be rule, rule_dynamics, evasive or a .zip of learned attackers, got {attacker!r}")
    if not _is_zip(defender) and defender not in DEFENDER_CHOICES:
        raise ValueError(f"--defender must be random, greedy or a .zip of defenders, got {defender!r}")
    kwargs: dict[str, Any] = {}
    for side in (attacker, defender):
        if _is_zip(side):
            kwargs = {**_zip_kwargs(side), **kwargs}  # the defender's options win (it is read last, kept first)
    kwargs.update(env_kwargs or {})
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    agents = _is_zip(attacker) or attacker in (RULE_DYNAMICS, EVASIVE)  # attackers are agents of the env
    game = teams_env_id(scenario) if agents else rule_env_id(scenario)
    env = make_vec_env(game, n_envs=n_envs, seed=seed, env_kwargs=kwargs)
    env.scenario["env_kwargs"] = {k: v for k, v in kwargs.items() if k != "render_mode"}
    env.action_space.seed(seed)
    try:
        sides, names = _play_sides(env, game, scenario, {"attacker": attacker, "defender": defender}, actions, device)
        policy = PairingPolicy(env, sides, deterministic)
    except BaseException:
        env.close()
        raise
    return Pairing(env, policy, game, names)


def _play_sides(
    env: MultiAgentVecEnv,
    game: str,
    scenario: str,
    choices: Mapping[str, str | Path],
    actions: Mapping[str, str | None],
    device: str,
) -> tuple[dict[str, Any], dict[str, str]]:
    """:return: team -> what acts on its slots (a loaded zip or a policy name), and team -> its name"""
    sides: dict[str, Any] = {}
    names: dict[str, str] = {}
    for team, side in choices.items():
        if team not in env.layout.team_names:
            continue  # rule attackers live inside the env
        names[team] = str(side)
        if side == RULE_DYNAMICS:
            side = "rule"  # the env's scripted policy on the attackers' slots
        sides[team] = _load_side(side, team, scenario, device) if _is_zip(side) else str(side)
        if isinstance(sides[team], BaseAlgorithm):
            _check_spaces(side, team, sides[team], env, game)
        if actions.get(team) is not None and isinstance(sides[team], JointActorModel):
            sides[team].deterministic_action = actions[team]
    names.setdefault("attacker", "rule")
    return sides, names


def _team_actions(deterministic_action: str | Mapping[str, str] | None) -> dict[str, str | None]:
    """:return: team -> the deterministic action that overrides its zip's (None: the zip's own)
    :raises ValueError: for a team other than attacker / defender"""
    if not isinstance(deterministic_action, Mapping):
        return {"attacker": deterministic_action, "defender": deterministic_action}
    unknown = sorted(set(deterministic_action) - {"attacker", "defender"})
    if unknown:
        raise ValueError(f"deterministic_action: unknown team(s) {unknown}; use attacker and/or defender")
    return dict(deterministic_action)


def _load_side(path: str | Path, team: str, scenario: str, device: str) -> BaseAlgorithm:
    metadata = read_model_metadata(path)
    if metadata is None:
        raise ValueError(f"{path} was not saved by sb3_marl (no metadata): cannot tell which team it plays")
    trained_team = metadata.get("team") or (
        "defender" if str(metadata.get("env_id", "")).startswith("DefenseAttack-") else None
    )
    if trained_team is not None and trained_team != team:
        raise ValueError(f"{path} is a {trained_team} model; it cannot play the {team}s")
    trained_id = str(metadata.get("env_id") or "")
    if _DEFENSE_ID.match(trained_id) and scenario_of(trained_id) != scenario:
        raise ValueError(f"{path} was trained on {trained_id} ({scenario_of(trained_id)}); this pairing plays {scenario}")
    return load(path, env=None, device=device)


def _check_spaces(path: str | Path, team: str, model: BaseAlgorithm, env: MultiAgentVecEnv, game: str) -> None:
    """:raises ScenarioMismatchError: when the zip's observations or actions are not those of the env's slots"""
    obs, act = model.observation_space, model.action_space
    if (
        obs.shape == env.observation_space.shape
        and type(act) is type(env.action_space)
        and act.shape == env.action_space.shape
    ):
        return
    raise ScenarioMismatchError(
        f"{path} acts on observations {obs.shape} with actions {act}; the {team}s of {game} with these env_kwargs "
        f"{dict(env.scenario.get('env_kwargs') or {})} have {env.observation_space.shape} and {env.action_space}: "
        "play it with the env_kwargs it was trained with"
    )


def evaluate_pairing(
    env_id: str,
    attacker: str | Path = "rule",
    defender: str | Path = "greedy",
    n_episodes: int = 100,
    n_envs: int = 0,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    deterministic: bool = True,
    device: str = "cpu",
    deterministic_action: str | Mapping[str, str] | None = None,
    on_episode: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """
    Play a pairing over ``n_episodes`` copy episodes and summarize them (MAR, MHR, MSR, ...). The episodes are those
    of ``seed`` (env copy ``k`` seeded ``seed + k``) whatever seeds the zips were trained with, and stochastic actions
    draw from generators seeded ``seed``.

    :param deterministic_action: MADDPG zips act with this deterministic action (:func:`build_pairing`)
    :param on_episode: called with the episodes done (:func:`~sb3_marl.evaluation.evaluate_episodes`)
    :return: the summary (``env``, ``attacker``, ``defender``, ``episodes``, means of the env's metrics, and
        ``deterministic_action``: team -> the deterministic action of each MADDPG zip that played)
    """
    pairing = build_pairing(
        env_id, attacker, defender, n_envs=n_envs or min(n_episodes, 50), seed=seed, env_kwargs=env_kwargs,
        deterministic=deterministic, device=device, deterministic_action=deterministic_action,
    )  # fmt: skip
    actions = {
        team: side.deterministic_action for team, side in pairing.policy.sides.items() if isinstance(side, JointActorModel)
    }
    try:
        seed_evaluation(pairing.env, seed)  # after the zips' loads, which seed the global generators with their own
        result = evaluate_episodes(pairing.policy, pairing.env, n_eval_episodes=n_episodes, on_episode=on_episode)
    finally:
        pairing.env.close()
    return {
        "env": pairing.env_id,
        "attacker": pairing.names["attacker"],
        "defender": pairing.names["defender"],
        "seed": seed,
        **result.summary(),
        "deterministic_action": actions,
    }
