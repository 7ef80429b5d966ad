"""
Table 3 (seed 002): learned attackers against learned defenders, beside the rule-attacker rows of Table 2.

The learned rows are team runs (:mod:`sb3_marl.experiments.run_teams`, ``train.py --algo teams``) in
``<results>/runs/teams_<method>_<scenario>_s<seed>/``; the rule rows are read from the Table 2 runs of the same method,
scenario and seed (``<table2 results>/runs/<method>_<scenario>_s<seed>/result.json``, read only). The t-test is the
paper's: learned attackers against rule attackers, per method, scenario and metric (two-tailed ``ttest_ind``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sb3_marl.config import INIT_ACTOR_KEY
from sb3_marl.experiments.grid import PAPER_GAME, PAPER_MADDPG, SCENARIOS, TRAINING_WINDOW, GridRow, RunSpec, _kv
from sb3_marl.experiments.metrics import TABLE_METRICS, mean_curve, moving_average, read_episode_metrics
from sb3_marl.experiments.run_one import EPISODES_FILE
from sb3_marl.experiments.runner import GridRunner, read_result, runs_folder
from sb3_marl.experiments.table2 import ALPHA, EVALUATIONS, Cell, collect, fmt, fmt_p, scale, ttest

#: Table 3 of the paper (SPEC 3.1): scenario -> method -> attackers (``rule`` / ``learned``) -> metric -> (mean, std).
PAPER_TABLE3: dict[str, dict[str, dict[str, dict[str, tuple[float, float]]]]] = {
    "2v2": {
        "ddpg": {
            "rule": {"MAR": (58.64, 3.27), "MHR": (1.97, 0.21), "MSR": (3.86, 3.27)},
            "learned": {"MAR": (10.07, 0.59), "MHR": (0.83, 0.22), "MSR": (1.63, 0.47)},
        },
        "maddpg": {
            "rule": {"MAR": (62.24, 0.95), "MHR": (0.16, 0.02), "MSR": (0.33, 0.40)},
            "learned": {"MAR": (10.47, 0.62), "MHR": (0.16, 0.20), "MSR": (0.76, 1.01)},
        },
    },
    "3v2": {
        "ddpg": {
            "rule": {"MAR": (71.22, 1.02), "MHR": (3.57, 0.34), "MSR": (8.86, 0.85)},
            "learned": {"MAR": (12.53, 2.61), "MHR": (4.11, 1.89), "MSR": (11.83, 5.45)},
        },
        "maddpg": {
            "rule": {"MAR": (79.36, 2.74), "MHR": (2.32, 0.31), "MSR": (6.16, 0.65)},
            "learned": {"MAR": (14.29, 2.56), "MHR": (2.87, 1.92), "MSR": (8.40, 5.71)},
        },
    },
    "5v3": {
        "ddpg": {
            "rule": {"MAR": (122.59, 15.64), "MHR": (10.52, 2.54), "MSR": (40.09, 8.35)},
            "learned": {"MAR": (65.42, 12.27), "MHR": (9.67, 3.31), "MSR": (39.26, 12.06)},
        },
        "maddpg": {
            "rule": {"MAR": (140.96, 3.33), "MHR": (7.54, 0.91), "MSR": (30.66, 1.99)},
            "learned": {"MAR": (61.47, 6.39), "MHR": (11.43, 1.20), "MSR": (47.60, 4.38)},
        },
    },
    "6v4": {
        "ddpg": {
            "rule": {"MAR": (185.84, 10.73), "MHR": (10.71, 1.13), "MSR": (45.66, 3.94)},
            "learned": {"MAR": (150.99, 15.36), "MHR": (8.17, 2.70), "MSR": (45.67, 3.94)},
        },
        "maddpg": {
            "rule": {"MAR": (242.06, 9.74), "MHR": (6.81, 0.67), "MSR": (31.80, 1.52)},
            "learned": {"MAR": (136.85, 18.84), "MHR": (11.51, 2.78), "MSR": (53.20, 13.05)},
        },
    },
}

#: The paper's significant differences (its stars on the learned rows).
PAPER_STARS: dict[tuple[str, str], tuple[str, ...]] = {
    **{(sc, "ddpg"): ("MAR",) for sc in SCENARIOS},
    ("2v2", "maddpg"): ("MAR",),
    ("3v2", "maddpg"): ("MAR",),
    ("5v3", "maddpg"): ("MAR", "MHR", "MSR"),
    ("6v4", "maddpg"): ("MAR", "MHR", "MSR"),
}


def _both(values: Mapping[str, Any]) -> dict[str, Any]:
    """The same overrides for both teams (``<team>.<key>``)."""
    return {f"{team}.{key}": value for team in ("attacker", "defender") for key, value in values.items()}


#: Defender agent-steps of critic-only learning in the warm-started rows (10% of Table 2's 1M), so that a fresh
#: critic does not steer the copied actor before it has learned that actor's values.
WARM_CRITIC_STEPS = 100_000
#: The attackers' event bonus of the ``_ab`` row: the defenders' tuned ``event_bonus`` (zoo_configs/teams.yml).
TUNED_ATTACKER_BONUS = 2.0

_PAPER_TEAM = {key: value for key, value in PAPER_MADDPG.items() if key != "n_envs"}
#: Learned-attacker rows: the same method for both teams (SPEC 3.5), with Table 2's configuration of that method.
TEAM_ROWS: dict[str, GridRow] = {
    "ddpg": GridRow(
        "ddpg",
        "DDPG",
        "teams",
        "paper",
        hyperparams={"n_envs": PAPER_MADDPG["n_envs"], **_both({**_PAPER_TEAM, "local_critic": True})},
        env_kwargs=PAPER_GAME,
        note="Table 1 for both teams; MADDPG with local critics",
    ),
    "maddpg": GridRow(
        "maddpg",
        "MADDPG",
        "teams",
        "paper",
        hyperparams={"n_envs": PAPER_MADDPG["n_envs"], **_both(_PAPER_TEAM)},
        env_kwargs=PAPER_GAME,
        note="Table 1 for both teams; each critic sees both teams (SPEC B12)",
    ),
    "maddpg_tuned": GridRow(
        "maddpg_tuned",
        "MADDPG",
        "teams",
        "tuned",
        note="zoo_configs/teams.yml: the tuned defenders' MADDPG configuration (zoo_configs/maddpg.yml) for both teams",
    ),
    "maddpg_tuned_warm": GridRow(
        "maddpg_tuned_warm",
        "MADDPG",
        "teams",
        "tuned, warm",
        hyperparams={"defender.critic_warmup": WARM_CRITIC_STEPS},
        note="MADDPG/MADDPG tuned, defenders warm-started from Table 2: as `maddpg_tuned`, but the defenders' actor "
        "starts from the final actor of Table 2's `maddpg_tuned` run of the same scenario and seed (rule attackers; "
        "`teams.defender.init_actor_from`), their critic and the attackers from scratch; the defenders' actor "
        f"stays fixed for their first {WARM_CRITIC_STEPS:,} agent-steps after warm-up while their new critic "
        "learns its values (`critic_warmup`)",
    ),
}
TEAM_ROWS["maddpg_tuned_warm_ab"] = replace(
    TEAM_ROWS["maddpg_tuned_warm"],
    name="maddpg_tuned_warm_ab",
    config="tuned, warm, attacker bonus",
    env_kwargs={"attacker_event_bonus": TUNED_ATTACKER_BONUS},
    note="as `maddpg_tuned_warm`, and the attackers get the mirror of the defenders' event bonus: "
    f"+{TUNED_ATTACKER_BONUS:g} for a hit, -{TUNED_ATTACKER_BONUS:g} when captured (`attacker_event_bonus`)",
)
#: ``critic_warmup`` of the best-response row: more defender agent-steps than any run has, so the defenders' copied
#: actor never changes (their critic still learns, unused: a frozen team is not a separate mode of the trainer).
FROZEN_ACTOR_STEPS = 10**12
TEAM_ROWS["maddpg_tuned_br"] = replace(
    TEAM_ROWS["maddpg_tuned_warm_ab"],
    name="maddpg_tuned_br",
    config="tuned, attackers' best response",
    hyperparams={"defender.critic_warmup": FROZEN_ACTOR_STEPS},
    note="the attackers' best response to the trained Table 2 defenders: as `maddpg_tuned_warm_ab`, but the "
    "defenders' actor copied from Table 2's `maddpg_tuned` run never changes (`critic_warmup` longer than the run), "
    "so the learned and the rule attackers face the very same defenders",
)
#: Env copies (of the tuned 16) whose attackers the rule plays in the opponent-mixing row.
MIX_RULE_COPIES = 8
TEAM_ROWS["maddpg_tuned_mix"] = replace(
    TEAM_ROWS["maddpg_tuned_warm_ab"],
    name="maddpg_tuned_mix",
    config="tuned, warm, attacker bonus, rule mix",
    hyperparams={
        **TEAM_ROWS["maddpg_tuned_warm_ab"].hyperparams,
        "attacker.scripted_copies": MIX_RULE_COPIES,
        "attacker.scripted_policy": "rule",
    },
    note="opponent mixing: as `maddpg_tuned_warm_ab`, but in the first "
    f"{MIX_RULE_COPIES} of the 16 env copies the rule attackers (full thrust at the zone, through the learned "
    "attackers' dynamics) play instead of the learned ones (`teams.attacker.scripted_copies`), so the defenders "
    "keep meeting them; the attackers' buffer stores the executed rule actions there; the train columns include "
    "those copies",
)
#: The attackers' actor of the behaviour-cloning rows: Table 2's layers, and the deterministic action of SPEC 0.2
#: (``softmax(logits)``), which a clone of the rule's mixed headings needs (an argmax would round them to one axis).
CLONED_ATTACKER_POLICY = {"net_arch": [64, 64], "activation_fn": "nn.ReLU", "deterministic_action": "softmax"}
#: Env steps (of the 16 copies) of the rule-attacker data the attackers' actor is fitted to.
CLONE_STEPS = 1000
TEAM_ROWS["maddpg_tuned_bc"] = replace(
    TEAM_ROWS["maddpg_tuned_warm_ab"],
    name="maddpg_tuned_bc",
    config="tuned, warm, attacker bonus, attackers cloned",
    hyperparams={
        **TEAM_ROWS["maddpg_tuned_warm_ab"].hyperparams,
        "attacker.clone_policy": "rule",
        "attacker.clone_steps": CLONE_STEPS,
        "attacker.critic_warmup": WARM_CRITIC_STEPS,
        "attacker.policy_kwargs": CLONED_ATTACKER_POLICY,
    },
    note="as `maddpg_tuned_warm_ab`, but the attackers' actor starts as a behaviour clone of the rule attackers "
    f"(`teams.attacker.clone_policy: rule`, {CLONE_STEPS} env steps of data) and stays fixed for their first "
    f"{WARM_CRITIC_STEPS:,} agent-steps after warm-up while their critic learns (`critic_warmup`); the attackers "
    "play the softmax of their logits (the clone of the rule's mixed headings), the defenders the argmax",
)
TEAM_ROWS["maddpg_tuned_bc_br"] = replace(
    TEAM_ROWS["maddpg_tuned_bc"],
    name="maddpg_tuned_bc_br",
    config="tuned, attackers cloned, best response",
    hyperparams={**TEAM_ROWS["maddpg_tuned_bc"].hyperparams, "defender.critic_warmup": FROZEN_ACTOR_STEPS},
    note="as `maddpg_tuned_bc`, but the defenders' actor copied from Table 2 never changes (as `maddpg_tuned_br`): "
    "does reinforcement learning improve the cloned rule attackers against fixed defenders?",
)
#: ``attacker_shaping_gamma`` of the shaped rows: the tuned attackers' ``gamma`` (zoo_configs/teams.yml), as
#: potential-based shaping needs.
TUNED_GAMMA = 0.95
_SHAPED = {"attacker_event_bonus": TUNED_ATTACKER_BONUS, "attacker_shaping_gamma": TUNED_GAMMA}
_SHAPING_NOTE = (
    "the attackers' eq. (6) gets potential-based shaping (`attacker_shaping_gamma: 0.95`, Phi = -|p| / (1 - gamma)), "
    "so that their reward is their progress towards the zone; MAR keeps eq. (6)"
)
for _name, _base, _label, _note in (
    (
        "maddpg_tuned_pg_br",
        "maddpg_tuned_br",
        "tuned, attackers shaped, best response",
        " (Table 2 defenders frozen, attackers from scratch)",
    ),
    ("maddpg_tuned_pg", "maddpg_tuned_warm_ab", "tuned, warm, attackers shaped", ""),
    ("maddpg_tuned_bc_pg_br", "maddpg_tuned_bc_br", "tuned, attackers cloned and shaped, best response", ""),
    ("maddpg_tuned_bc_pg", "maddpg_tuned_bc", "tuned, warm, attackers cloned and shaped", ""),
):
    TEAM_ROWS[_name] = replace(
        TEAM_ROWS[_base], name=_name, config=_label, env_kwargs=_SHAPED, note=f"as `{_base}`{_note}, but {_SHAPING_NOTE}"
    )


def _add_variants(variants: tuple[tuple[str, str, str], ...], hyperparams: Mapping[str, Any], note: str) -> None:
    """Add rows ``(name, base row, config label)`` to :data:`TEAM_ROWS`: each is its base with ``hyperparams`` on top."""
    for name, base, label in variants:
        TEAM_ROWS[name] = replace(
            TEAM_ROWS[base],
            name=name,
            config=label,
            hyperparams={**TEAM_ROWS[base].hyperparams, **hyperparams},
            note=f"as `{base}`, but {note}",
        )


_MASK_NOTE = (
    "the attackers' actor learns only from the attackers still active (`mask_inactive_agents`: a captured or hit "
    "attacker's samples, whose actions move nothing, stay out of the actor loss)"
)
_add_variants(
    (
        ("maddpg_tuned_mask_br", "maddpg_tuned_pg_br", "tuned, attackers shaped and masked, best response"),
        ("maddpg_tuned_bc_mask_br", "maddpg_tuned_bc_pg_br", "tuned, attackers cloned, shaped and masked, best response"),
        ("maddpg_tuned_mask", "maddpg_tuned_pg", "tuned, warm, attackers shaped and masked"),
        ("maddpg_tuned_bc_mask", "maddpg_tuned_bc_pg", "tuned, warm, attackers cloned, shaped and masked"),
    ),
    {"attacker.mask_inactive_agents": True},
    _MASK_NOTE,
)
#: Weight of the attackers' Q-filtered cloning term in the ``_qf`` rows (``bc_weight``).
QF_BC_WEIGHT = 1.0
_QF_NOTE = (
    "the attackers' actor loss also pulls it towards the rule's action wherever their critic rates the rule's action "
    f"above the actor's own (Q-filtered behaviour cloning, Nair et al. 2018 eq. 5; `bc_policy: rule`, `bc_weight: "
    f"{QF_BC_WEIGHT:g}`), so that learning keeps what the rule does well"
)
_add_variants(
    (
        ("maddpg_tuned_qf_br", "maddpg_tuned_bc_pg_br", "tuned, attackers cloned, shaped and Q-filtered, best response"),
        ("maddpg_tuned_qf", "maddpg_tuned_bc_pg", "tuned, warm, attackers cloned, shaped and Q-filtered"),
    ),
    {"attacker.bc_policy": "rule", "attacker.bc_weight": QF_BC_WEIGHT},
    _QF_NOTE,
)
#: The defenders of the ``_fw`` rows: fully warm, the Table 2 actor and critic copied (``init_critic``) into a
#: critic that does not see the attackers' inputs (``see_opponents: false``, the critic of Table 2), so no warm-up.
_FULL_WARM_NOTE = (
    "the defenders start fully warm: Table 2's actor *and critic* are copied (`init_critic: true`), their critic does "
    "not see the attackers' observations and actions (`see_opponents: false`: the critic Table 2 trained, which sees "
    "the attackers only through the defenders' observations) and needs no warm-up (`critic_warmup: 0`), so the "
    "defenders go on learning from where Table 2 stopped"
)
_add_variants(
    (
        ("maddpg_tuned_qf_fw", "maddpg_tuned_qf", "tuned, fully warm, attackers cloned, shaped and Q-filtered"),
        ("maddpg_tuned_pg_fw", "maddpg_tuned_pg", "tuned, fully warm, attackers shaped"),
    ),
    {"defender.init_critic": True, "defender.see_opponents": False, "defender.critic_warmup": 0},
    _FULL_WARM_NOTE,
)
#: The scripted attackers the ``_ev`` rows clone and Q-filter towards instead of the rule: the evasive attackers
#: (``envs/defense_attack/policies.py``), which hit more than the rule against Table 2's defenders (``evasion``).
EVASIVE_PRIOR = {"attacker.clone_policy": "evasive", "attacker.bc_policy": "evasive"}
_add_variants(
    (
        (
            "maddpg_tuned_ev_br",
            "maddpg_tuned_qf_br",
            "tuned, attackers cloned from evasive, shaped and Q-filtered, best response",
        ),
        (
            "maddpg_tuned_ev_fw",
            "maddpg_tuned_qf_fw",
            "tuned, fully warm, attackers cloned from evasive, shaped and Q-filtered",
        ),
    ),
    EVASIVE_PRIOR,
    "the attackers' prior is the evasive scripted policy instead of the rule: their actor starts as its clone "
    "(`clone_policy: evasive`) and the Q-filtered cloning term pulls towards its action (`bc_policy: evasive`)",
)
#: The ``_evc`` rows' close clone of the evasive attackers: a wider actor (the critic keeps 2 x 64), five times the
#: data and more Adam steps. Before learning, against Table 2's 5v3 defenders of seeds 0-1 (``experiments clone_fit``,
#: ``results/clone_fit.md``), the default fit (2 x 64, 1000 env steps, 3000 Adam steps) leaves a mean L1 of 0.14 to
#: the script's action and hits 2.3 pp less than the script; this one leaves 0.05 and hits 0.5 pp less.
CLOSE_CLONE = {
    "attacker.policy_kwargs": {
        "net_arch": {"pi": [256, 256], "qf": [64, 64]},
        "activation_fn": "nn.ReLU",
        "deterministic_action": "softmax",
    },
    "attacker.clone_steps": 5000,
    "attacker.clone_gradient_steps": 20000,
}
_add_variants(
    (
        (
            "maddpg_tuned_evc_br",
            "maddpg_tuned_ev_br",
            "tuned, attackers closely cloned from evasive, shaped and Q-filtered, best response",
        ),
        (
            "maddpg_tuned_evc_fw",
            "maddpg_tuned_ev_fw",
            "tuned, fully warm, attackers closely cloned from evasive, shaped and Q-filtered",
        ),
    ),
    CLOSE_CLONE,
    "the attackers' clone of the evasive policy is closer: a 2 x 256 actor (`net_arch: {pi: [256, 256], qf: [64, 64]}`) "
    "fitted on 5000 env steps of data (`clone_steps`) with 20000 Adam steps (`clone_gradient_steps`)",
)
#: Rows whose defenders' actor starts from a Table 2 run of the same scenario and seed: row -> that Table 2 method
#: (also the row's rule-attacker row).
WARM_STARTS: dict[str, str] = {
    name: "maddpg_tuned"
    for name in (
        "maddpg_tuned_warm",
        "maddpg_tuned_warm_ab",
        "maddpg_tuned_br",
        "maddpg_tuned_mix",
        "maddpg_tuned_bc",
        "maddpg_tuned_bc_br",
        "maddpg_tuned_pg_br",
        "maddpg_tuned_pg",
        "maddpg_tuned_bc_pg_br",
        "maddpg_tuned_bc_pg",
        "maddpg_tuned_mask_br",
        "maddpg_tuned_bc_mask_br",
        "maddpg_tuned_mask",
        "maddpg_tuned_bc_mask",
        "maddpg_tuned_qf_br",
        "maddpg_tuned_qf",
        "maddpg_tuned_qf_fw",
        "maddpg_tuned_pg_fw",
        "maddpg_tuned_ev_br",
        "maddpg_tuned_ev_fw",
        "maddpg_tuned_evc_br",
        "maddpg_tuned_evc_fw",
    )
}
TABLE3_METHODS: tuple[str, ...] = ("ddpg", "maddpg")

#: Defender agent-steps of a run when ``--timesteps`` is not given (Table 2's zoo configs: 1M).
DEFAULT_DEFENDER_STEPS = 1_000_000


def shared_timesteps(scenario: str, defender_steps: int) -> int:
    """
    :param scenario: ``<N>v<M>``
    :param defender_steps: agent-steps of the defenders (the unit of the Table 2 runs)
    :return: agent-steps of the shared env that give the defenders that many (``defender_steps / M x (N + M)``)
    """
    n, m = (int(x) for x in scenario.split("v"))
    return math.ceil(defender_steps / m) * (n + m)


def table2_method(method: str) -> str:
    """:return: the Table 2 method of a Table 3 row's rule-attacker row (and warm start): the row's own name, or the
    method its defenders start from"""
    return WARM_STARTS.get(method, method)


def table2_zip(table2_results: Path, method: str, scenario: str, seed: int) -> Path:
    """
    :param table2_results: the Table 2 results folder
    :param method: the Table 2 method (``maddpg_tuned``)
    :param scenario: ``<N>v<M>``
    :param seed: the seed
    :return: the final defenders' zip of that Table 2 run (absolute)
    :raises FileNotFoundError: without a finished run or its zip, naming the Table 2 command that makes it
    """
    run_dir = runs_folder(table2_results) / f"{method}_{scenario}_s{seed}"
    result = read_result(run_dir)
    path = run_dir / str(result.get("model_path", "")) if result is not None else None
    if path is None or not path.is_file():
        what = f"{run_dir}/result.json" if result is None else f"its model {path}"
        raise FileNotFoundError(
            f"the defenders' warm start needs the finished Table 2 run {method}_{scenario}_s{seed} (no {what}): run "
            f"`python -m sb3_marl.experiments table2 --algos {method} --scenarios {scenario} --seeds {seed + 1} "
            f"--results {table2_results}` first, or pass its results folder with --table2-results"
        )
    return path.resolve()


@dataclass(frozen=True)
class TeamRunSpec(RunSpec):
    """
    A Table 3 run (``--algo teams``); ``timesteps`` counts defender agent-steps, as the Table 2 runs do.

    :param table2_results: the Table 2 results folder (rows of :data:`WARM_STARTS` read their warm start there;
        ``None``: ``results``)
    """

    table2_results: Path | None = None

    def init_actor_from(self) -> Path | None:
        """:return: the zip the defenders' actor starts from (rows of :data:`WARM_STARTS`), else None
        :raises FileNotFoundError: if that Table 2 run has not finished"""
        if self.row.name not in WARM_STARTS:
            return None
        results = self.table2_results if self.table2_results is not None else Path("results")
        return table2_zip(results, WARM_STARTS[self.row.name], self.scenario, self.seed)

    @property
    def name(self) -> str:
        """Run folder name: ``teams_<method>_<scenario>_s<seed>`` (apart from the Table 2 runs)."""
        return f"teams_{self.row.name}_{self.scenario}_s{self.seed}"

    @property
    def env_id(self) -> str:
        """The learned-attacker id of the scenario."""
        return f"DefenseAttackTeams-{self.scenario}-v0"

    def argv(self, out: Path) -> list[str]:
        """:return: arguments of ``python -m sb3_marl.experiments.run_teams``"""
        argv = RunSpec.argv(self, out)
        if "-n" in argv:
            argv = argv[: argv.index("-n")] + argv[argv.index("-n") + 2 :]
        steps = self.timesteps if self.timesteps is not None else DEFAULT_DEFENDER_STEPS
        init = self.init_actor_from()
        if init is not None:
            item = _kv({f"defender.{INIT_ACTOR_KEY}": str(init)})
            argv = (
                [*argv[: argv.index("-params") + 1], *item, *argv[argv.index("-params") + 1 :]]
                if "-params" in argv
                else [*argv, "-params", *item]
            )
        return [*argv, "-n", str(shared_timesteps(self.scenario, steps))]


def build_team_grid(
    methods: Sequence[str],
    scenarios: Sequence[str],
    seeds: Sequence[int],
    timesteps: int | None = None,
    eval_episodes: int = 1000,
    window: int = TRAINING_WINDOW,
    table2_results: Path | None = None,
) -> list[TeamRunSpec]:
    """:return: every (method, scenario, seed) team run, seed-major (``table2_results``: where warm-started rows find
    their Table 2 runs)"""
    unknown = [m for m in methods if m not in TEAM_ROWS]
    if unknown:
        raise KeyError(f"unknown method(s) {unknown}; known: {', '.join(TEAM_ROWS)}")
    return [
        TeamRunSpec(TEAM_ROWS[m], sc, seed, timesteps, eval_episodes, window, table2_results)
        for seed in seeds
        for sc in scenarios
        for m in methods
    ]


class TeamGridRunner(GridRunner):
    """The grid runner with ``run_teams`` subprocesses."""

    def command(self, spec: RunSpec) -> list[str]:
        """:return: the subprocess command of a team run"""
        command = super().command(spec)
        command[command.index("sb3_marl.experiments.run_one")] = "sb3_marl.experiments.run_teams"
        return command


def rule_results(
    table2_results: Path, methods: Sequence[str], scenarios: Sequence[str], seeds: Sequence[int]
) -> list[dict[str, Any]]:
    """
    :param table2_results: the Table 2 results folder
    :return: the finished Table 2 runs of those methods (:func:`table2_method`), scenarios and seeds (``result.json``
        with ``paper_name`` = the Table 3 method; missing ones skipped)
    """
    found = []
    for seed in seeds:
        for scenario in scenarios:
            for method in methods:
                result = read_result(runs_folder(table2_results) / f"{table2_method(method)}_{scenario}_s{seed}")
                if result is not None:  # a warm-started row's rule row is the Table 2 method it starts from
                    found.append({**result, "paper_name": method})
    return found


def _paper(scenario: str, method: str, attackers: str, metric: str) -> str:
    value = PAPER_TABLE3.get(scenario, {}).get(method, {}).get(attackers, {}).get(metric)
    if value is None:
        return "n/a"
    star = "*" if attackers == "learned" and metric in PAPER_STARS.get((scenario, method), ()) else ""
    return fmt(value[0], value[1], metric, star)


def render_markdown(
    learned: Sequence[Mapping[str, Any]],
    rule: Sequence[Mapping[str, Any]],
    scenarios: Sequence[str],
    methods: Sequence[str],
    pending: int = 0,
) -> str:
    """
    :param learned: ``result.json`` of the team runs
    :param rule: ``result.json`` of the Table 2 runs (rule attackers)
    :param scenarios: scenarios in table order
    :param methods: methods (``ddpg``, ``maddpg``, ``maddpg_tuned``)
    :param pending: team runs without a result yet
    :return: the ``table3.md`` text
    """
    cells = {
        (kind, evaluation): collect(results, evaluation)
        for kind, results in (("learned", learned), ("rule", rule))
        for evaluation in EVALUATIONS
    }
    seeds = sorted({int(r["seed"]) for r in learned})
    lines = [
        "# Table 3: learned attackers vs learned defenders",
        "",
        f"{len(learned)} team runs (seeds {seeds}) beside {len(rule)} Table 2 runs of the same methods (rule attackers).",
        "Both teams learn with the same method (SPEC 3.5). Ours: mean ± std over seeds; MHR and MSR in %. "
        f"**train** = the last {TRAINING_WINDOW} training episodes (the paper's evaluation); **eval** = the final "
        "models, deterministic, fixed seeds. MAR sums the rewards of every trained agent (eq. 29): defenders only in "
        "the rule rows, attackers and defenders in the learned rows. "
        f"`*` = p < {ALPHA}, two-tailed `scipy.stats.ttest_ind` of the learned-attacker row against the rule row.",
        "",
        "| At v Df | At Pol | Df Pol | config | seeds | MAR train | MHR train | MSR train | MAR eval | MHR eval | MSR eval "
        "| MAR paper | MHR paper | MSR paper |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    tests: list[str] = []
    not_run: list[str] = []
    for method in methods:
        row = TEAM_ROWS[method]
        for scenario in scenarios:
            ran = any((scenario, method) in cells[("learned", evaluation)] for evaluation in EVALUATIONS)
            if not ran and row.config != "paper":  # a variant row not run in this scenario: listed in the notes
                not_run.append(f"`{method}` {scenario}")
                continue
            pvalues: dict[tuple[str, str], float] = {}
            for evaluation in EVALUATIONS:
                a = cells[("learned", evaluation)].get((scenario, method), Cell())
                b = cells[("rule", evaluation)].get((scenario, method), Cell())
                for metric in TABLE_METRICS:
                    pvalues[(evaluation, metric)] = ttest(a.values.get(metric, []), b.values.get(metric, []))[1]
            for kind in ("rule", "learned"):
                columns: list[str] = []
                n_seeds = 0
                for evaluation in EVALUATIONS:
                    cell = cells[(kind, evaluation)].get((scenario, method), Cell())
                    n_seeds = max(n_seeds, len(cell.values.get("MHR", [])))
                    for metric in TABLE_METRICS:
                        p = pvalues[(evaluation, metric)]
                        star = "*" if kind == "learned" and not math.isnan(p) and p < ALPHA else ""
                        columns.append(fmt(cell.mean(metric), cell.std(metric), metric, star))
                paper_method = method if row.config == "paper" else ""  # tuned rows have no paper values
                paper = [_paper(scenario, paper_method, kind, m) for m in TABLE_METRICS]
                attackers = "Rule" if kind == "rule" else row.label
                lines.append(
                    f"| {scenario} | {attackers} | {row.label} | {row.config} | {n_seeds} | "
                    + " | ".join(columns + paper)
                    + " |"
                )
            for evaluation in EVALUATIONS:
                ps = " | ".join(fmt_p(pvalues[(evaluation, m)]) for m in TABLE_METRICS)
                tests.append(f"| {scenario} | {row.label} ({row.config}) | {evaluation} | {ps} |")
    lines += [
        "",
        "## t-tests: learned attackers vs rule attackers (same method, scenario)",
        "",
        "| At v Df | method | evaluation | p MAR | p MHR | p MSR |",
        "|---|---|---|---|---|---|",
        *tests,
        "",
        "## Notes",
        "",
    ]
    for method in methods:
        row = TEAM_ROWS[method]
        lines.append(
            f"- {row.label}/{row.label} ({row.config}): {row.note}; rule row = Table 2's `{table2_method(method)}` runs."
        )
    if pending:
        lines.append(f"- {pending} team run(s) of the grid have no result yet (failed or not run).")
    if not_run:
        lines.append(f"- No team run yet, so no rows: {', '.join(not_run)}.")
    lines.append("- Paper values: SPEC 3.1, Table 3 (stars as in the paper); tuned rows have no paper values.")
    return "\n".join(lines) + "\n"


def plot_curves(
    runs: Sequence[tuple[RunSpec, Path]], scenarios: Sequence[str], out_dir: Path, window: int = TRAINING_WINDOW
) -> list[Path]:
    """
    ``table3_<metric>.png``: moving averages of the team runs' training episodes against defender agent-steps, mean
    over seeds, one line per method, one subplot per scenario.

    :return: the PNG paths
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = [(spec, read_episode_metrics(d / EPISODES_FILE)) for spec, d in runs if (d / EPISODES_FILE).is_file()]
    paths = []
    for metric in TABLE_METRICS:
        fig, axes = plt.subplots(1, len(scenarios), figsize=(max(6.0, 4.5 * len(scenarios)), 4.0), squeeze=False)
        for ax, scenario in zip(axes[0], scenarios, strict=True):
            for name, row in TEAM_ROWS.items():
                curves = [
                    moving_average(frame, metric, window)
                    for spec, frame in frames
                    if spec.scenario == scenario and spec.row.name == name and metric in frame
                ]
                x, y = mean_curve(curves)
                if len(x):
                    ax.plot(x, y * scale(metric), label=f"{row.label}/{row.label} ({row.config}), {len(curves)} seed(s)")
            ax.set_title(f"{scenario}, learned attackers")
            ax.set_xlabel("defender agent-steps")
            ax.set_ylabel(f"{metric} (%)" if metric in ("MHR", "MSR") else metric)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
        fig.suptitle(f"{metric}: moving average over {window} training episodes, mean over seeds", fontsize=10)
        fig.tight_layout()
        path = Path(out_dir) / f"table3_{metric}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def write_summary_json(path: Path, learned: Sequence[Mapping[str, Any]]) -> None:
    """Write the per-run final numbers (for scripts)."""
    rows = [
        {k: r.get(k) for k in ("paper_name", "scenario", "seed", "timesteps", "training_eval", "final_eval")} for r in learned
    ]
    path.write_text(json.dumps(rows, indent=2, sort_keys=True, default=str) + "\n")
