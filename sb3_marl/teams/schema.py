"""
Team-training blocks (``zoo_configs/teams.yml``) as typed data: a run (:class:`TeamsRun`) of one model per team
(:class:`TeamSpec`). Each team's algorithm hyperparameters are checked against its ``__init__`` like a single-model
block (:mod:`sb3_marl.config_schema`); every other key is a field of these dataclasses, read and checked from its type
(:mod:`sb3_marl.teams.knobs`), so a new key is one field with its ``help``.

A team's block stays flat: ``algo``, the keys of its parts (:class:`WarmStart`, :class:`Clone`, :class:`Scripted`),
``frozen``, its algorithm's hyperparameters and, for MADDPG/DDPG, the keys of how it learns
(:mod:`sb3_marl.teams.learner_options`)::

    DefenseAttackTeams-5v3-v0:
      n_envs: 16
      n_timesteps: !!float 2e6          # agent-steps of the shared env
      env_kwargs: {time_in_obs: true}
      teams:
        attacker: {algo: maddpg, learning_rate: !!float 1e-3, clone_policy: rule}
        defender: {algo: maddpg, init_actor_from: defender.zip, frozen: true}

The discounts of potential-based shaping among the env kwargs are the gamma of the team they shape
(:mod:`sb3_marl.common.shaping_discount`): filled when missing or ``auto``, refused when another.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_marl.common.shaping_discount import fill_shaping_discounts, learner_gamma
from sb3_marl.config_schema import select_block, validate_block
from sb3_marl.config_values import ConfigError
from sb3_marl.safe_yaml import read_config_file
from sb3_marl.teams.knobs import knob, knob_names, plain_knobs, read_knobs
from sb3_marl.teams.learner_options import check_renamed_keys, team_schema

__all__ = [
    "DEFAULT_CLONE_STEPS",
    "TEAMS_TOP_KEYS",
    "TEAM_KEYS",
    "Clone",
    "Scripted",
    "TeamSpec",
    "TeamsRun",
    "WarmStart",
    "load_team_hyperparams",
    "validate_teams_file",
]

#: ``clone_steps`` when only ``clone_policy`` is given.
DEFAULT_CLONE_STEPS = 1000
_SCRIPTED_POLICY = "the name of one of the env's scripted policies (e.g. rule for the defense game's attackers)"


@dataclass(frozen=True)
class WarmStart:
    """
    The team's actor (and actor target) start from a saved zip's (:mod:`sb3_marl.teams.warm_start`).

    :param init_actor_from: the zip (only its type is checked here: the file is read when a run starts)
    :param init_critic: copy its critic (and critic target) too, which needs a critic of the same inputs (MADDPG
        ``critic_sees_opponents: false``)
    """

    init_actor_from: str = knob("the path of a saved .zip")
    init_critic: bool = knob("copy the critic of init_actor_from's zip too", default=False)


@dataclass(frozen=True)
class Clone:
    """
    The team's actor is first fitted to a scripted policy of the env (:mod:`sb3_marl.teams.behaviour_cloning`).

    :param clone_policy: the scripted policy
    :param clone_steps: env steps of data the fit uses
    :param clone_gradient_steps: Adam steps of the fit (None: the module's ``CLONE_GRADIENT_STEPS``)
    """

    clone_policy: str = knob(_SCRIPTED_POLICY)
    clone_steps: int = knob("env steps of data the actor is fitted on", default=DEFAULT_CLONE_STEPS, minimum=1)
    clone_gradient_steps: int | None = knob("Adam steps of the fit", default=None, minimum=1)


@dataclass(frozen=True)
class Scripted:
    """
    Opponent mixing: a scripted policy of the env plays the team in the first env copies
    (:meth:`sb3_marl.teams.TeamTrainer.script`).

    :param scripted_policy: the scripted policy
    :param scripted_copies: the env copies it plays, at least 1 and below ``n_envs``
    """

    scripted_policy: str = knob(_SCRIPTED_POLICY)
    scripted_copies: int = knob("the number of env copies it plays (the first ones)", minimum=1)


@dataclass(frozen=True, kw_only=True)
class TeamSpec:
    """
    One team of a run: its algorithm, and how its model starts and plays.

    :param algo: its ``--algo`` name
    :param hyperparams: its algorithm's typed keyword arguments (``policy`` included) and learner options
        (:mod:`sb3_marl.teams.learner_options`)
    :param plain_hyperparams: the same as plain data, sorted (``config.yml``)
    :param start: a warm start from a saved zip
    :param clone: a behaviour-cloning start from a scripted policy
    :param scripted: opponent mixing
    :param frozen: the model plays (its policy collects, sampling as in training) but never learns: no gradient step,
        no replay addition (:mod:`sb3_marl.teams.frozen`)
    """

    algo: str
    hyperparams: dict[str, Any]
    plain_hyperparams: dict[str, Any]
    start: WarmStart | None = None
    clone: Clone | None = None
    scripted: Scripted | None = None
    frozen: bool = knob("never train the team's model (its policy plays)", default=False)

    @property
    def saved(self) -> dict[str, Any]:
        """The team's block as plain data: ``algo``, its hyperparameters and the keys it sets."""
        return {"algo": self.algo, **self.plain_hyperparams, **plain_knobs(self)}


@dataclass(frozen=True, kw_only=True)
class TeamsRun:
    """
    A team-training block: one run, one model per team.

    :param n_envs: env copies of the shared env
    :param n_timesteps: agent-steps of the shared env (every agent of every copy)
    :param env_kwargs: env keyword arguments (with the shaping discounts filled in)
    :param teams: team -> its spec, in the block's order
    """

    n_envs: int = knob("env copies of the shared env", default=1, minimum=1)
    n_timesteps: int = knob("agent-steps of the shared env", minimum=1)
    env_kwargs: dict[str, Any] = knob("env keyword arguments", factory=dict)  # noqa: RUF009  (a dataclasses.field)
    teams: dict[str, TeamSpec] = field(default_factory=dict)

    @property
    def saved(self) -> dict[str, Any]:
        """The block as plain data (``config.yml``)."""
        return {**plain_knobs(self), "env_kwargs": dict(self.env_kwargs), "teams": {t: s.saved for t, s in self.teams.items()}}

    # Per-key views of the teams (the form of the former ``TeamsConfig``).
    @property
    def algos(self) -> dict[str, str]:
        """team -> ``--algo`` name"""
        return {team: spec.algo for team, spec in self.teams.items()}

    @property
    def hyperparams(self) -> dict[str, dict[str, Any]]:
        """team -> typed keyword arguments of its algorithm"""
        return {team: spec.hyperparams for team, spec in self.teams.items()}

    @property
    def init_actor_from(self) -> dict[str, str]:
        """team -> the zip its actor starts from, for the warm-started teams"""
        return {team: spec.start.init_actor_from for team, spec in self.teams.items() if spec.start is not None}

    @property
    def init_critic(self) -> frozenset[str]:
        """the teams whose critic is copied from their zip too"""
        return frozenset(team for team, spec in self.teams.items() if spec.start is not None and spec.start.init_critic)

    @property
    def scripted(self) -> dict[str, tuple[str, int]]:
        """team -> ``(scripted_policy, scripted_copies)``"""
        return {t: (s.scripted.scripted_policy, s.scripted.scripted_copies) for t, s in self.teams.items() if s.scripted}

    @property
    def cloned(self) -> dict[str, tuple[str, int]]:
        """team -> ``(clone_policy, clone_steps)``"""
        return {t: (s.clone.clone_policy, s.clone.clone_steps) for t, s in self.teams.items() if s.clone}

    @property
    def clone_gradient_steps(self) -> dict[str, int]:
        """team -> Adam steps of its clone's fit, for the teams that set them"""
        return {t: s.clone.clone_gradient_steps for t, s in self.teams.items() if s.clone and s.clone.clone_gradient_steps}

    @property
    def frozen(self) -> frozenset[str]:
        """the teams whose model never learns"""
        return frozenset(team for team, spec in self.teams.items() if spec.frozen)


#: Keys of a team-training block.
TEAMS_TOP_KEYS = tuple(f.name for f in dataclasses.fields(TeamsRun))
#: Keys of a team's block that are not hyperparameters of its algorithm.
TEAM_KEYS = ("algo", *knob_names(TeamSpec))
#: Keys of a single-model block that belong to the whole run, not to one team's algorithm.
_RUN_KEYS = frozenset(knob_names(TeamsRun)) | {"normalize", "frame_stack", "num_cpus"}


def _read_team(team_block: Any, path: Path, name: str, team: str, algos: Mapping[str, type]) -> TeamSpec:
    """:return: a team's spec, its algorithm's hyperparameters checked against its ``__init__``"""
    where = f"{name}.teams.{team}"
    prefix = f"{path}: block {where!r}"
    if not isinstance(team_block, dict) or "algo" not in team_block:
        raise ConfigError(f"{prefix}: expected a mapping with 'algo' (one of {sorted(algos)}), got {team_block!r}")
    algo = team_block["algo"]
    if algo not in algos:
        close = difflib.get_close_matches(str(algo), list(algos), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise ConfigError(f"{prefix}: unknown algo {algo!r}; {hint}valid algos: {', '.join(sorted(algos))}")
    check_renamed_keys(team_block, f"{path}: block {name!r}", team)
    rest = {key: value for key, value in team_block.items() if key not in TEAM_KEYS}
    misplaced = sorted(_RUN_KEYS & set(rest))
    if misplaced:
        raise ConfigError(f"{prefix}: {misplaced} belong to the whole run: set them beside 'teams'")
    typed, plain = validate_block(rest, path, str(algo), where, team_schema(algos[algo]), require_timesteps=False)
    spec = TeamSpec(algo=str(algo), hyperparams=typed, plain_hyperparams=plain, **read_knobs(TeamSpec, team_block, prefix))
    if spec.start is not None and spec.clone is not None:
        raise ConfigError(
            f"{prefix}: clone_policy and init_actor_from both set the actor's starting weights: keep one of them"
        )
    return spec


def _read_block(block: Any, path: Path, name: str, algos: Mapping[str, type], team_names: Collection[str] | None) -> TeamsRun:
    """:return: a block's run; ConfigError naming the file, the block, the key and the closest valid choice"""
    prefix = f"{path}: block {name!r}"
    if not isinstance(block, dict):
        raise ConfigError(f"{prefix}: expected a mapping with {', '.join(TEAMS_TOP_KEYS)}, got {block!r}")
    for key in block:
        if key not in TEAMS_TOP_KEYS:
            close = difflib.get_close_matches(str(key), TEAMS_TOP_KEYS, n=1)
            hint = f"did you mean {close[0]!r}?" if close else "algorithm hyperparameters go under teams.<team>"
            raise ConfigError(f"{prefix}: unknown key {key!r} of a team-training block ({', '.join(TEAMS_TOP_KEYS)}); {hint}")
    run = TeamsRun(**read_knobs(TeamsRun, block, prefix))
    teams = block.get("teams")
    if not isinstance(teams, dict) or not teams:
        raise ConfigError(f"{prefix}: 'teams' must map each team name to {{algo: <name>, <hyperparameters>}}, got {teams!r}")
    if team_names is not None:
        for team in teams:
            if team not in team_names:
                close = difflib.get_close_matches(str(team), list(team_names), n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise ConfigError(f"{prefix}: unknown team {team!r}; {hint}the env's teams are {sorted(team_names)}")
        absent = [team for team in team_names if team not in teams]
        if absent:
            raise ConfigError(f"{prefix}: no entry for team(s) {absent} under 'teams' (every team needs an algo)")
    specs: dict[str, TeamSpec] = {}
    for team, team_block in teams.items():
        specs[team] = spec = _read_team(team_block, path, name, team, algos)
        if spec.scripted is not None and spec.scripted.scripted_copies >= run.n_envs:
            raise ConfigError(
                f"{path}: block '{name}.teams.{team}': scripted_copies={spec.scripted.scripted_copies} must be below "
                f"n_envs={run.n_envs} (the team's model must play some copies): lower it or raise n_envs"
            )
    return dataclasses.replace(run, teams=specs)


def _with_shaping_discounts(run: TeamsRun, env_id: str, algos: Mapping[str, type], where: str) -> TeamsRun:
    """:return: the run with the env's shaping discounts filled from (and checked against) its teams' gamma"""

    def gamma_of(team: str | None) -> float | None:
        specs = list(run.teams.values()) if team is None else [run.teams[team]] if team in run.teams else []
        gammas = {learner_gamma(algos.get(spec.algo), spec.hyperparams) for spec in specs}
        if len(gammas) > 1:
            raise ConfigError(
                f"{where}: the shaping of every agent needs one gamma; the teams have {sorted(map(str, gammas))}"
            )
        return gammas.pop() if gammas else None

    env_kwargs = fill_shaping_discounts(env_id, run.env_kwargs, gamma_of, where=where, error=ConfigError)
    return run if env_kwargs == run.env_kwargs else dataclasses.replace(run, env_kwargs=env_kwargs)


def _split_team_overrides(overrides: Mapping[str, Any] | None) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """``team.key`` overrides go to that team's block, the others to the top level."""
    top: dict[str, Any] = {}
    per_team: dict[str, dict[str, Any]] = {}
    for key, value in (overrides or {}).items():
        team, dot, rest = key.partition(".")
        if dot and rest:
            per_team.setdefault(team, {})[rest] = value
        else:
            top[key] = value
    return top, per_team


def load_team_hyperparams(
    path: str | Path,
    env_id: str,
    algos: Mapping[str, type],
    *,
    team_names: Collection[str] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> TeamsRun:
    """
    Load a team-training block (see the module docstring); every team's block is checked against its algorithm's
    ``__init__`` like a single-model block.

    :param path: the YAML file
    :param env_id: the env id whose block is wanted (else ``default``)
    :param algos: ``--algo`` name -> class (``sb3_marl.registry.ALGOS``)
    :param team_names: the env's teams (checked when given: unknown and missing teams are errors)
    :param overrides: ``-params`` values; ``<team>.<key>`` ones go to that team, ``env_kwargs`` refine the block's
    :return: the run
    :raises ConfigError: naming the file, the block, the key and the closest valid choice
    """
    path = Path(path)
    data = read_config_file(path)
    name = select_block(data, path, env_id)
    block = data[name]
    top, per_team = _split_team_overrides(overrides)
    if top or per_team:
        if not isinstance(block, dict):
            raise ConfigError(f"{path}: block {name!r}: expected a mapping, got {block!r}")
        block = copy.deepcopy(block)
        if isinstance(block.get("env_kwargs"), dict) and isinstance(top.get("env_kwargs"), dict):
            top = {**top, "env_kwargs": {**block["env_kwargs"], **top["env_kwargs"]}}
        block.update(top)
        teams = block.setdefault("teams", {})
        for team, values in per_team.items():
            if not isinstance(teams, dict) or team not in teams:
                raise ConfigError(f"{path}: block {name!r}: override {team}.* names no team of {sorted(teams or {})}")
            teams[team] = {**teams[team], **values}
    run = _read_block(block, path, name, algos, team_names)
    return _with_shaping_discounts(run, env_id, algos, f"{path}: block {name!r}, key 'env_kwargs'")


def validate_teams_file(path: str | Path, algos: Mapping[str, type], valid_env_ids: Collection[str] | None = None) -> None:
    """
    Validate every block of a team-training YAML file.

    :param path: the file
    :param algos: ``--algo`` name -> class
    :param valid_env_ids: if given, every top-level key must be ``default`` or one of these
    :raises ConfigError: on the first problem found
    """
    path = Path(path)
    for name, block in read_config_file(path).items():
        if valid_env_ids is not None and name != "default" and name not in valid_env_ids:
            close = difflib.get_close_matches(name, list(valid_env_ids), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{path}: unknown env id {name!r}{hint}")
        run = _read_block(block, path, name, algos, None)
        if name != "default":
            _with_shaping_discounts(run, name, algos, f"{path}: block {name!r}, key 'env_kwargs'")
