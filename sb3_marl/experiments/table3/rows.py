"""
The rows of Table 3: learned attackers against learned defenders, both teams with the same method (SPEC 3.5), and
the variants of the tuned row that the study explored (warm starts, a frozen Table 2 team, reward terms, cloned
attackers, extra actor-loss terms).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from sb3_marl.experiments.core.grid import GridRow
from sb3_marl.experiments.table2.grid import PAPER_GAME, PAPER_MADDPG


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
