"""Warm start of a team's actor from a saved single-team zip (``teams.<team>.init_actor_from``)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3 import PPO

import envs  # noqa: F401  (registers the ids)
from envs.defense_attack import DefenseAttackConfig, DefenseAttackCore
from sb3_marl import make_vec_env
from sb3_marl.cli.train import build_parser, parse_arguments
from sb3_marl.cli.train_teams import run_teams
from sb3_marl.config import ConfigError, load_hyperparams, load_team_hyperparams
from sb3_marl.experiments.cli import main as experiments_main
from sb3_marl.experiments.table2.grid import TUNED_GAME
from sb3_marl.experiments.table3.grid import build_team_grid, rule_results, shared_timesteps, table2_method
from sb3_marl.experiments.table3.report import render_markdown
from sb3_marl.experiments.table3.rows import TEAM_ROWS
from sb3_marl.experiments.table3.run_teams import parse as run_teams_parse
from sb3_marl.maddpg import MADDPG
from sb3_marl.registry import ALGOS
from sb3_marl.saving import load, save_model
from sb3_marl.teams import TeamModelSpec, TeamTrainer
from sb3_marl.teams.team_checkpoints import resume_teams
from sb3_marl.teams.warm_start import WarmStartError
from sb3_marl.vec_env.team_vec_env import team_views

ROOT = Path(__file__).resolve().parents[1]
TEAMS_ID = "DefenseAttackTeams-2v2-v0"
TINY: dict[str, Any] = {
    "learning_starts": 32,
    "batch_size": 32,
    "train_freq": 1,
    "buffer_size": 2000,
    "policy_kwargs": {"net_arch": [16]},
}


def train_source(path: Path, env_id: str = "DefenseAttack-2v2-v0", env_kwargs: dict[str, Any] | None = None) -> Path:
    """A tiny Table 2-like defenders' MADDPG (rule attackers), trained a few gradient steps and saved."""
    env = make_vec_env(env_id, n_envs=2, seed=5, env_kwargs=dict(TUNED_GAME if env_kwargs is None else env_kwargs))
    model = MADDPG("MlpPolicy", env, seed=5, **TINY)
    model.learn(160)
    zip_path = save_model(model, path, env=env)
    env.close()
    return zip_path


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return train_source(tmp_path_factory.mktemp("source") / "DefenseAttack-2v2-v0")


def trainer(
    init: Path | None,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    init_critic: bool = False,
    frozen: bool = False,
    **defender: Any,
) -> TeamTrainer:
    env = make_vec_env(TEAMS_ID, n_envs=2, seed=seed, env_kwargs=dict(TUNED_GAME if env_kwargs is None else env_kwargs))
    specs = {
        "attacker": TeamModelSpec(MADDPG, dict(TINY), "maddpg"),
        "defender": TeamModelSpec(MADDPG, {**TINY, **defender}, "maddpg", init, init_critic=init_critic, frozen=frozen),
    }
    return TeamTrainer(env, specs, seed=seed)


def actor_state(model: Any) -> dict[str, th.Tensor]:
    return {k: v for k, v in model.policy.state_dict().items() if k.split(".")[0] in ("actor", "actor_target")}


def test_warm_start_copies_the_actor_only_and_predicts_as_the_source(source: Path) -> None:
    """After the warm start the defender's actor and actor target equal the zip's exactly; the critic is the one an
    identically seeded run without warm start builds (fresh, and the random stream is unchanged: the attackers too);
    at step 0 the warm-started defenders act as the source model on defender observations."""
    saved = load(source, device="cpu")
    warm = trainer(source)
    cold = trainer(None)
    defender = warm.models["defender"]
    assert warm.warm_starts["defender"]["path"] == str(source) and "attacker" not in warm.warm_starts
    src_actor, own_actor = actor_state(saved), actor_state(defender)
    assert src_actor.keys() == own_actor.keys() and len(own_actor) > 0
    for key in src_actor:
        assert th.equal(src_actor[key], own_actor[key]), key
    assert not all(th.equal(own_actor[k], actor_state(cold.models["defender"])[k]) for k in own_actor)
    cold_state = cold.models["defender"].policy.state_dict()
    for key, value in defender.policy.state_dict().items():
        if key.split(".")[0] not in ("actor", "actor_target"):
            assert th.equal(value, cold_state[key]), key  # critic, critic target: freshly initialised
    for a, b in zip(warm.models["attacker"].policy.parameters(), cold.models["attacker"].policy.parameters(), strict=True):
        assert th.equal(a, b)
    obs = warm.views["defender"].reset()
    assert obs.shape[1:] == saved.observation_space.shape
    np.testing.assert_array_equal(defender.predict(obs, deterministic=True)[0], saved.predict(obs, deterministic=True)[0])
    for t in (warm, cold):
        t.close()


def test_warm_start_errors_name_the_key_the_path_and_the_fix(source: Path, tmp_path: Path) -> None:
    """Missing file; another algorithm (PPO zip); another scenario (3v2 zip in a 2v2 run: obs 24 vs 19); other
    env_kwargs (same shape, other attacker order; other shape without the tuned options); normalization statistics
    beside the zip; other actor layers."""
    missing = tmp_path / "nope.zip"
    with pytest.raises(
        WarmStartError, match=r"teams\.defender\.init_actor_from: no saved model at .*nope\.zip.*remove the key"
    ):
        trainer(missing)

    ppo_env = make_vec_env("DefenseAttack-2v2-v0", n_envs=1, seed=0, env_kwargs=dict(TUNED_GAME))
    ppo = PPO("MlpPolicy", ppo_env, n_steps=8, batch_size=8, n_epochs=1, policy_kwargs={"net_arch": [16]})
    ppo_zip = save_model(ppo, tmp_path / "ppo", env=ppo_env)
    with pytest.raises(WarmStartError, match=r"init_actor_from: .*ppo\.zip holds a PPO model .*the defender team is a MADDPG"):
        trainer(ppo_zip)

    wide = train_source(tmp_path / "DefenseAttack-3v2-v0", "DefenseAttack-3v2-v0")
    with pytest.raises(WarmStartError, match=r"trained on observations Box\(24,\) \(DefenseAttack-3v2-v0.*have Box\(19,\)"):
        trainer(wide)
    plain = train_source(tmp_path / "plain", env_kwargs={})
    with pytest.raises(WarmStartError, match=r"trained on observations Box\(16,\).*same scenario and env_kwargs"):
        trainer(plain)
    index_order = train_source(tmp_path / "index", env_kwargs={**TUNED_GAME, "attacker_order": "index"})
    with pytest.raises(WarmStartError, match=r"other env_kwargs \(attacker_order: 'index' there, 'threat' here\)"):
        trainer(index_order)

    normalized = tmp_path / "norm" / "DefenseAttack-2v2-v0.zip"
    (normalized.parent / "DefenseAttack-2v2-v0").mkdir(parents=True)
    shutil.copy(source, normalized)
    (normalized.parent / "DefenseAttack-2v2-v0" / "vecnormalize.pkl").write_bytes(b"stats")
    with pytest.raises(WarmStartError, match=r"normalized observations .*vecnormalize\.pkl.*without normalize"):
        trainer(normalized)

    with pytest.raises(WarmStartError, match=r"other layers .*policy_kwargs\.net_arch"):
        trainer(source, policy_kwargs={"net_arch": [32]})


def test_config_key_and_params_override(source: Path, tmp_path: Path) -> None:
    """``init_actor_from`` is a team key of teams.yml, settable with ``-params defender.init_actor_from:PATH``, not passed
    to the algorithm, kept in the saved block; a non-string is refused."""
    config = load_team_hyperparams(
        ROOT / "zoo_configs" / "teams.yml", TEAMS_ID, ALGOS, overrides={"defender.init_actor_from": str(source)}
    )
    assert config.init_actor_from == {"defender": str(source)}
    assert "init_actor_from" not in config.hyperparams["defender"]
    assert config.saved["teams"]["defender"]["init_actor_from"] == str(source)
    assert "init_actor_from" not in config.saved["teams"]["attacker"]
    bad = tmp_path / "teams.yml"
    bad.write_text(yaml.safe_dump({TEAMS_ID: {"n_timesteps": 10, "teams": {
        "attacker": {"algo": "maddpg"}, "defender": {"algo": "maddpg", "init_actor_from": 3}}}}))  # fmt: skip
    with pytest.raises(ValueError, match=r"init_actor_from must be the path of a saved \.zip"):
        load_team_hyperparams(bad, TEAMS_ID, ALGOS)


def test_table2_tuned_defenders_fit_the_tuned_team_runs() -> None:
    """The tuned teams blocks (teams.yml) and the DefenseAttack-* blocks of maddpg.yml have the same env_kwargs and
    no normalization, so a Table 2 tuned defender zip has the team env's defender observation space; and the defender
    observations of both games are the same function of the state (same entities' positions, velocities, stop flags
    and time): copying the state of a learned-attacker game into a rule-attacker one gives equal defender obs."""
    for scenario in ("2v2", "3v2", "5v3", "6v4"):
        teams = load_team_hyperparams(ROOT / "zoo_configs" / "teams.yml", f"DefenseAttackTeams-{scenario}-v0", ALGOS)
        _, single = load_hyperparams(ROOT / "zoo_configs" / "maddpg.yml", "maddpg", f"DefenseAttack-{scenario}-v0")
        assert teams.env_kwargs == single["env_kwargs"] and "normalize" not in single
        for team in ("attacker", "defender"):  # the same actor, acting the same way in evaluations
            team_kwargs = teams.saved["teams"][team]["policy_kwargs"]
            assert team_kwargs["net_arch"] == single["policy_kwargs"]["net_arch"]
            assert team_kwargs["deterministic_action"] == single["policy_kwargs"]["deterministic_action"] == "argmax"
        n, m = (int(x) for x in scenario.split("v"))
        rule_env = make_vec_env(f"DefenseAttack-{scenario}-v0", n_envs=1, env_kwargs=single["env_kwargs"])
        team_env = make_vec_env(f"DefenseAttackTeams-{scenario}-v0", n_envs=1, env_kwargs=teams.env_kwargs)
        views = team_views(team_env, team_env.layout.team_names)
        assert views["defender"].observation_space == rule_env.observation_space, scenario
        assert views["defender"].action_space == rule_env.action_space
        rule_env.close()
        team_env.close()

        kwargs = dict(n_attackers=n, n_defenders=m, **teams.env_kwargs)
        learned = DefenseAttackCore(DefenseAttackConfig(attacker_policy="learned", **kwargs), n_copies=4)
        rule = DefenseAttackCore(DefenseAttackConfig(attacker_policy="rule", **kwargs), n_copies=4)
        rng = np.random.default_rng(0)
        learned.reset(np.arange(4), [np.random.default_rng(k) for k in range(4)])
        rule.reset(np.arange(4), [np.random.default_rng(k) for k in range(4)])
        for _ in range(12):
            learned.step(rng.dirichlet(np.ones(5), size=(4, n + m)))
            for name in ("att_pos", "att_vel", "def_pos", "def_vel", "stopped", "hit", "captured", "t"):
                setattr(rule, name, getattr(learned, name).copy())
            np.testing.assert_array_equal(learned.observations()[:, n:], rule.observations())


def test_resume_does_not_apply_the_warm_start_again(source: Path, tmp_path: Path) -> None:
    """``train.py --algo teams -params defender.init_actor_from:ZIP --save-freq K``: config.yml records the key, the
    defenders start from the zip; then the zip is removed and the run resumed from its first checkpoint: it resumes
    (the zip is not read again) with the checkpoint's weights, and trains to the end."""
    k = 64 * 8  # agent-steps of the shared env: 2 copies x 4 agents x 64 env steps
    logs = tmp_path / "logs"
    zip_copy = tmp_path / "src" / "DefenseAttack-2v2-v0.zip"
    zip_copy.parent.mkdir()
    shutil.copy(source, zip_copy)
    params = [
        *("n_envs:2", "attacker.learning_starts:32", "defender.learning_starts:32", "attacker.batch_size:32"),
        *("defender.batch_size:32", "attacker.buffer_size:2000", "defender.buffer_size:2000"),
        *("attacker.policy_kwargs:{net_arch: [16]}", "defender.policy_kwargs:{net_arch: [16]}"),
        f"defender.init_actor_from:{zip_copy}",
    ]
    argv = ["--algo", "teams", "--env", TEAMS_ID, "-n", str(2 * k), "--seed", "1", "-f", str(logs), "--save-freq", str(k)]
    args = build_parser().parse_args([*argv, "-params", *params])
    run = run_teams(args)
    assert run.trainer.warm_starts["defender"]["path"] == str(zip_copy)
    saved = yaml.safe_load((run.save_path / TEAMS_ID / "config.yml").read_text())
    assert saved["teams"]["defender"]["init_actor_from"] == str(zip_copy)

    zip_copy.unlink()
    shutil.rmtree(run.save_path / "checkpoints" / f"step_{2 * k}")
    env = make_vec_env(TEAMS_ID, n_envs=2, seed=1, env_kwargs=dict(TUNED_GAME))
    resumed, manifest = resume_teams(run.save_path, env, device="cpu")
    assert int(manifest["step"]) == k and resumed.warm_starts == {}
    checkpointed = load(run.save_path / "checkpoints" / f"step_{k}" / "defender_model.zip", device="cpu")
    source_actor = actor_state(load(source, device="cpu"))
    for key, value in actor_state(resumed.models["defender"]).items():
        assert th.equal(value, actor_state(checkpointed)[key]), key
    assert not all(th.equal(v, source_actor[key]) for key, v in actor_state(resumed.models["defender"]).items())
    resumed.close()

    again = run_teams(parse_arguments(build_parser(), ["--resume", str(run.save_path)]))
    assert again.resumed_from == k and again.trainer.warm_starts == {}
    assert again.trainer.models["defender"].num_timesteps == 2 * k // 2


def fake_table2_run(results: Path, scenario: str, seed: int, model: Path) -> Path:
    """A finished Table 2 ``maddpg_tuned`` run folder (result.json + its zip)."""
    run_dir = results / "runs" / f"maddpg_tuned_{scenario}_s{seed}"
    rel = Path("train/maddpg") / f"DefenseAttack-{scenario}-v0_1" / f"DefenseAttack-{scenario}-v0.zip"
    (run_dir / rel).parent.mkdir(parents=True)
    shutil.copy(model, run_dir / rel)
    result = {"paper_name": "maddpg_tuned", "scenario": scenario, "seed": seed, "model_path": str(rel)}
    (run_dir / "result.json").write_text(json.dumps(result))
    return run_dir / rel


def test_table3_warm_row_passes_the_table2_zip_of_its_scenario_and_seed(source: Path, tmp_path: Path) -> None:
    """``maddpg_tuned_warm``: the run of (5v3, seed 1) passes ``defender.init_actor_from`` = the Table 2
    ``maddpg_tuned_5v3_s1`` zip under ``--table2-results`` (absolute), and run_teams parses it; its rule row reads
    Table 2's ``maddpg_tuned`` runs; without the Table 2 run, the spec and ``table3`` name the Table 2 command; the
    crossplay parser takes the method."""
    table2 = tmp_path / "table2"
    expected = fake_table2_run(table2, "5v3", 1, source)
    fake_table2_run(table2, "5v3", 0, source)
    specs = build_team_grid(["maddpg_tuned", "maddpg_tuned_warm"], ["5v3"], [1], timesteps=3000, table2_results=table2)
    cold, warm = specs
    assert cold.init_actor_from() is None and warm.name == "teams_maddpg_tuned_warm_5v3_s1"
    assert warm.init_actor_from() == expected.resolve()
    own, args, _ = run_teams_parse(warm.argv(tmp_path / "out"))
    assert args.hyperparams["defender.init_actor_from"] == str(expected.resolve())
    assert "attacker.init_actor_from" not in args.hyperparams
    assert own.paper_name == "maddpg_tuned_warm" and args.env == "DefenseAttackTeams-5v3-v0"
    assert args.n_timesteps == shared_timesteps("5v3", 3000) == 8000
    assert run_teams_parse(cold.argv(tmp_path / "cold"))[1].hyperparams in (None, {})

    rule = rule_results(table2, ["maddpg_tuned_warm"], ["5v3"], [0, 1, 2])
    assert [(r["paper_name"], r["seed"]) for r in rule] == [("maddpg_tuned_warm", 0), ("maddpg_tuned_warm", 1)]
    evals = {"final_eval": {"MAR": 1.0, "MHR": 0.1, "MSR": 0.2}, "training_eval": {"MAR": 1.0, "MHR": 0.1, "MSR": 0.2}}
    learned = [{"paper_name": "maddpg_tuned_warm", "scenario": "5v3", "seed": 0, **evals}]
    text = render_markdown(learned, [{**r, **evals} for r in rule], ["5v3"], ["maddpg_tuned_warm"])
    assert "| 5v3 | MADDPG | MADDPG | tuned, warm | 1 |" in text and "| 5v3 | Rule | MADDPG | tuned, warm | 2 |" in text
    assert "rule row = Table 2's `maddpg_tuned` runs" in text and "warm-started from Table 2" in text
    both = render_markdown(learned, [{**r, **evals} for r in rule], ["5v3", "6v4"], ["maddpg_tuned_warm", "maddpg"])
    assert "| 6v4 | MADDPG | MADDPG | tuned, warm |" not in both  # a variant row never run in 6v4: no rows
    assert "- No team run yet, so no rows: `maddpg_tuned_warm` 6v4." in both
    assert "| 6v4 | MADDPG | MADDPG | paper | 0 |" in both  # the paper's rows stay, run or not

    (missing,) = build_team_grid(["maddpg_tuned_warm"], ["6v4"], [2], table2_results=table2)
    command = f"table2 --algos maddpg_tuned --scenarios 6v4 --seeds 3 --results {table2}"
    with pytest.raises(FileNotFoundError, match=re.escape(command)):
        missing.argv(tmp_path / "x")
    common = ["--methods", "maddpg_tuned_warm", "--scenarios", "6v4", "--seeds", "3", "--results", str(tmp_path / "r")]
    assert experiments_main(["table3", *common, "--table2-results", str(table2)]) == 2
    assert not (tmp_path / "r" / "runs").exists()  # nothing started
    assert experiments_main(["crossplay", *common]) == 1  # accepted; no finished team runs


def test_reward_only_options_do_not_block_a_warm_start(source: Path) -> None:
    """A zip trained with other reward options (lam, event bonuses) fits: the actor's inputs and outputs are the same."""
    model = trainer(source, env_kwargs={**TUNED_GAME, "attacker_event_bonus": 2.0, "lam": 0.6}).models["defender"]
    src = load(source, device="cpu")
    for name, tensor in actor_state(src).items():
        assert th.equal(actor_state(model)[name], tensor), name


def test_best_response_row_keeps_the_table2_defenders_fixed_while_the_attackers_learn(source: Path) -> None:
    """``maddpg_tuned_br``: with the row's frozen defenders, a team run leaves the defenders' actor and actor target
    equal to the Table 2 zip after the attackers have taken gradient steps (their actor moved); nor does their critic
    learn (``frozen: true``, the trainer's mode)."""
    row = TEAM_ROWS["maddpg_tuned_br"]
    assert row.env_kwargs == {"attacker_event_bonus": 2.0} and table2_method("maddpg_tuned_br") == "maddpg_tuned"
    assert row.hyperparams == {"defender.frozen": True}
    run = trainer(source, frozen=True)
    attacker_before = {k: v.clone() for k, v in actor_state(run.models["attacker"]).items()}
    critic_state = lambda: {k: v for k, v in run.models["defender"].policy.state_dict().items() if k.startswith("critic.")}  # noqa: E731
    critic_before = {k: v.clone() for k, v in critic_state().items()}
    assert critic_before
    run.learn(400)
    src = actor_state(load(source, device="cpu"))
    for name, tensor in actor_state(run.models["defender"]).items():
        assert th.equal(tensor, src[name]), name
    assert any(not th.equal(v, attacker_before[k]) for k, v in actor_state(run.models["attacker"]).items())
    assert all(th.equal(v, critic_before[k]) for k, v in critic_state().items())
    run.close()


# Full warm start: the critic too (``init_critic: true`` with ``critic_sees_opponents: false``).


def test_an_opponent_blind_critic_has_the_single_team_inputs(source: Path) -> None:
    """``critic_sees_opponents: false``: the team critic takes no opponent inputs and the buffer keeps none, while the
    attackers' critic (default) still sees the defenders; a short run learns."""
    run = trainer(None, critic_sees_opponents=False)
    defender, attacker = run.models["defender"], run.models["attacker"]
    assert isinstance(defender, MADDPG) and isinstance(attacker, MADDPG)
    assert defender.n_opponents == 0 and attacker.n_opponents == 2
    saved = load(source, device="cpu")
    shapes = {k: v.shape for k, v in saved.policy.state_dict().items()}
    assert {k: v.shape for k, v in defender.policy.state_dict().items()} == shapes
    run.learn(400)
    assert defender._n_updates > 0 and defender.replay_buffer.n_opponents == 0
    run.close()


def test_init_critic_copies_actor_and_critic_exactly(source: Path) -> None:
    """With ``init_critic``, every policy weight (actor, critic and both targets) equals the zip's, so the team's
    critic gives the zip's Q values on the same inputs."""
    run = trainer(source, init_critic=True, critic_sees_opponents=False)
    defender = run.models["defender"]
    saved = load(source, device="cpu")
    for key, value in saved.policy.state_dict().items():
        assert th.equal(value, defender.policy.state_dict()[key]), key
    assert run.warm_starts["defender"]["modules"] == ["actor", "actor_target", "critic", "critic_target"]
    shape = saved.observation_space.shape
    assert shape is not None
    obs = th.as_tensor(np.random.default_rng(1).normal(size=(4, 2, shape[0])), dtype=th.float32)
    actions = th.softmax(th.randn(4, 2, 5), -1)
    assert isinstance(saved, MADDPG) and isinstance(defender, MADDPG)
    th.testing.assert_close(defender.policy.critic(obs, actions), saved.policy.critic(obs, actions))
    run.close()


def test_init_critic_errors_name_the_fix(source: Path, tmp_path: Path) -> None:
    """A critic that sees the other team cannot take the zip's; ``init_critic`` needs ``init_actor_from`` and a
    boolean, and is a team key kept in the saved block."""
    with pytest.raises(
        WarmStartError, match=r"init_critic: this team's critic also sees the other team.*critic_sees_opponents: false"
    ):
        trainer(source, init_critic=True)
    config = load_team_hyperparams(
        ROOT / "zoo_configs" / "teams.yml",
        TEAMS_ID,
        ALGOS,
        overrides={
            "defender.init_actor_from": str(source),
            "defender.init_critic": True,
            "defender.critic_sees_opponents": False,
        },
    )
    assert config.init_critic == frozenset({"defender"})
    assert (
        "init_critic" not in config.hyperparams["defender"]
        and config.hyperparams["defender"]["critic_sees_opponents"] is False
    )
    assert config.saved["teams"]["defender"]["init_critic"] is True
    for block, message in (
        ({"algo": "maddpg", "init_critic": True}, r"init_critic needs init_actor_from: the path of a saved \.zip"),
        ({"algo": "maddpg", "init_actor_from": str(source), "init_critic": "yes"}, r"init_critic must be true or false"),
    ):
        bad = tmp_path / "teams.yml"
        bad.write_text(
            yaml.safe_dump({TEAMS_ID: {"n_timesteps": 10, "teams": {"attacker": {"algo": "maddpg"}, "defender": block}}})
        )
        with pytest.raises(ConfigError, match=message):
            load_team_hyperparams(bad, TEAMS_ID, ALGOS)
