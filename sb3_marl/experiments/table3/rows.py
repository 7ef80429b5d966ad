"""
The rows of Table 3: learned attackers against learned defenders, both teams with the same method (SPEC 3.5). The
paper's configurations are two rows; the tuned family is one recipe a row (:mod:`sb3_marl.experiments.table3.recipes`),
from which every name, label, override, note and derived list (:data:`WARM_STARTS`) is computed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sb3_marl.experiments.core.grid import GridRow
from sb3_marl.experiments.table2.grid import PAPER_GAME, PAPER_MADDPG
from sb3_marl.experiments.table3.recipes import (
    AttackerStart,
    CloneFit,
    DefenderStart,
    Mixing,
    Prior,
    Recipe,
    Reward,
    Term,
    shaping,
)


def _both(values: Mapping[str, Any]) -> dict[str, Any]:
    """The same overrides for both teams (``<team>.<key>``)."""
    return {f"{team}.{key}": value for team in ("attacker", "defender") for key, value in values.items()}


_PAPER_TEAM = {key: value for key, value in PAPER_MADDPG.items() if key != "n_envs"}
#: The paper's configurations of Table 1 for both teams.
PAPER_ROWS: tuple[GridRow, ...] = (
    GridRow(
        "ddpg",
        "DDPG",
        "teams",
        "paper",
        hyperparams={"n_envs": PAPER_MADDPG["n_envs"], **_both({**_PAPER_TEAM, "local_critic": True})},
        env_kwargs=PAPER_GAME,
        note="Table 1 for both teams; MADDPG with local critics",
    ),
    GridRow(
        "maddpg",
        "MADDPG",
        "teams",
        "paper",
        hyperparams={"n_envs": PAPER_MADDPG["n_envs"], **_both(_PAPER_TEAM)},
        env_kwargs=PAPER_GAME,
        note="Table 1 for both teams; each critic sees both teams (SPEC B12)",
    ),
)

# ----------------------------------------------------------------------------------------------------- the parts
#: Defender agent-steps of critic-only learning in the warm-started rows (10% of Table 2's 1M), so that a fresh
#: critic does not steer the copied actor before it has learned that actor's values.
WARM_CRITIC_STEPS = 100_000
#: The Table 2 method the warm-started defenders start from (also their rows' rule-attacker row).
TABLE2_DEFENDERS = "maddpg_tuned"

COLD_DEFENDERS = DefenderStart(token="cold")
WARM = DefenderStart(label="warm", hyperparams={"defender.critic_warmup": WARM_CRITIC_STEPS}, warm_from=TABLE2_DEFENDERS)
#: Frozen: the Table 2 actor plays (sampling, as in training) and never learns (the trainer's ``frozen`` mode,
#: :mod:`sb3_marl.teams.frozen`), so the attackers learn a best response to it.
FROZEN = DefenderStart(token="br", label="best response", hyperparams={"defender.frozen": True}, warm_from=TABLE2_DEFENDERS)
#: Fully warm: the Table 2 actor and critic copied (``init_critic``) into a critic that does not see the attackers'
#: inputs (``critic_sees_opponents: false``, the critic of Table 2), so no warm-up.
FULLY_WARM = DefenderStart(
    token="fw",
    label="fully warm",
    hyperparams={"defender.critic_warmup": 0, "defender.init_critic": True, "defender.critic_sees_opponents": False},
    warm_from=TABLE2_DEFENDERS,
    note="the defenders start fully warm: Table 2's actor *and critic* are copied (`init_critic: true`), their critic "
    "does not see the attackers' observations and actions (`critic_sees_opponents: false`: the critic Table 2 trained, which "
    "sees the attackers only through the defenders' observations) and needs no warm-up (`critic_warmup: 0`), so the "
    "defenders go on learning from where Table 2 stopped",
)

#: The attackers' actor of the cloned rows: Table 2's layers, and the deterministic action of SPEC 0.2
#: (``softmax(logits)``), which a clone of the rule's mixed headings needs (an argmax would round them to one axis).
CLONED_ATTACKER_POLICY = {"net_arch": [64, 64], "activation_fn": "nn.ReLU", "deterministic_action": "softmax"}
#: Env steps (of the 16 copies) of the scripted data the attackers' actor is fitted to.
CLONE_STEPS = 1000
_CLONE = {"attacker.clone_steps": CLONE_STEPS, "attacker.critic_warmup": WARM_CRITIC_STEPS}
CLONE_FIT = CloneFit(hyperparams={**_CLONE, "attacker.policy_kwargs": CLONED_ATTACKER_POLICY})
#: A close clone: a wider actor (the critic keeps 2 x 64), five times the data and more Adam steps. Before learning,
#: against Table 2's 5v3 defenders of seeds 0-1 (``experiments clone_fit``, ``results/clone_fit.md``), the default fit
#: (2 x 64, 1000 env steps, 3000 Adam steps) leaves a mean L1 of 0.14 to the script's action and hits 2.3 pp less than
#: the script; this one leaves 0.05 and hits 0.5 pp less.
CLOSE_FIT = CloneFit(
    token="c",
    label="closely",
    hyperparams={
        **_CLONE,
        "attacker.clone_steps": 5000,
        "attacker.policy_kwargs": {
            "net_arch": {"pi": [256, 256], "qf": [64, 64]},
            "activation_fn": "nn.ReLU",
            "deterministic_action": "softmax",
        },
        "attacker.clone_gradient_steps": 20000,
    },
    note="the attackers' clone of the evasive policy is closer: a 2 x 256 actor (`net_arch: {pi: [256, 256], qf: [64, "
    "64]}`) fitted on 5000 env steps of data (`clone_steps`) with 20000 Adam steps (`clone_gradient_steps`)",
)
RULE = Prior(token="bc", policy="rule")
#: The evasive attackers (``envs/defense_attack/policies.py``), which hit more than the rule against Table 2's
#: defenders (``evasion``).
EVASIVE = Prior(
    token="ev",
    label="from evasive",
    policy="evasive",
    note="the attackers' prior is the evasive scripted policy instead of the rule: their actor starts as its clone "
    "(`clone_policy: evasive`) and the Q-filtered cloning term pulls towards its action (`bc_policy: evasive`)",
)
COLD_ATTACKERS = AttackerStart()

#: The attackers' event bonus: the defenders' tuned ``event_bonus`` (zoo_configs/teams.yml).
TUNED_ATTACKER_BONUS = 2.0
BONUS = Reward(token="ab", label="attacker bonus", env_kwargs={"attacker_event_bonus": TUNED_ATTACKER_BONUS})
SHAPED = Reward(
    token="pg",
    adjective="shaped",
    env_kwargs=shaping(TUNED_ATTACKER_BONUS),
    note="the attackers' eq. (6) gets potential-based shaping (`attacker_shaping_gamma: 0.95`, Phi = -|p| / (1 - "
    "gamma)), so that their reward is their progress towards the zone; MAR keeps eq. (6)",
)

MASK = Term(
    token="mask",
    label="masked",
    hyperparams={"attacker.mask_inactive_agents": True},
    note="the attackers' actor learns only from the attackers still active (`mask_inactive_agents`: a captured or hit "
    "attacker's samples, whose actions move nothing, stay out of the actor loss)",
)
#: Weight of the attackers' Q-filtered cloning term (``bc_weight``).
QF_BC_WEIGHT = 1.0
Q_FILTER = Term(
    token="qf",
    label="Q-filtered",
    hyperparams={"attacker.bc_weight": QF_BC_WEIGHT},
    pulls_to_prior=True,
    note="the attackers' actor loss also pulls it towards the {prior}'s action wherever their critic rates the {prior}'s "
    "action above the actor's own (Q-filtered behaviour cloning, Nair et al. 2018 eq. 5; `bc_policy: {prior}`, "
    f"`bc_weight: {QF_BC_WEIGHT:g}`), so that learning keeps what the {{prior}} does well",
)

#: Env copies (of the tuned 16) whose attackers the rule plays in the opponent-mixing row.
MIX_RULE_COPIES = 8
RULE_MIX = Mixing(
    token="mix",
    label="rule mix",
    hyperparams={"attacker.scripted_copies": MIX_RULE_COPIES, "attacker.scripted_policy": "rule"},
)

# --------------------------------------------------------------------------------------------------- the recipes
_CLONED = AttackerStart(RULE, CLONE_FIT)
_EV, _EVC = AttackerStart(EVASIVE, CLONE_FIT), AttackerStart(EVASIVE, CLOSE_FIT)
_QF = (Q_FILTER,)
_WARM_NOTE = (
    "MADDPG/MADDPG tuned, defenders warm-started from Table 2: as `maddpg_tuned`, but the defenders' actor starts from "
    "the final actor of Table 2's `maddpg_tuned` run of the same scenario and seed (rule attackers; "
    "`teams.defender.init_actor_from`), their critic and the attackers from scratch; the defenders' actor stays fixed "
    f"for their first {WARM_CRITIC_STEPS:,} agent-steps after warm-up while their new critic learns its values "
    "(`critic_warmup`)"
)
_BONUS_NOTE = (
    "as `maddpg_tuned_warm`, and the attackers get the mirror of the defenders' event bonus: "
    f"+{TUNED_ATTACKER_BONUS:g} for a hit, -{TUNED_ATTACKER_BONUS:g} when captured (`attacker_event_bonus`)"
)
_BR_NOTE = (
    "the attackers' best response to the trained Table 2 defenders: as `maddpg_tuned_warm_ab`, but the defenders' "
    "actor copied from Table 2's `maddpg_tuned` run never changes (`frozen: true`: it plays, sampling as in training, "
    "and never learns), so the learned and the rule attackers face the very same defenders"
)
_MIX_NOTE = (
    f"opponent mixing: as `maddpg_tuned_warm_ab`, but in the first {MIX_RULE_COPIES} of the 16 env copies the rule "
    "attackers (full thrust at the zone, through the learned attackers' dynamics) play instead of the learned ones "
    "(`teams.attacker.scripted_copies`), so the defenders keep meeting them; the attackers' buffer stores the executed "
    "rule actions there; the train columns include those copies"
)
_BC_NOTE = (
    "as `maddpg_tuned_warm_ab`, but the attackers' actor starts as a behaviour clone of the rule attackers "
    f"(`teams.attacker.clone_policy: rule`, {CLONE_STEPS} env steps of data) and stays fixed for their first "
    f"{WARM_CRITIC_STEPS:,} agent-steps after warm-up while their critic learns (`critic_warmup`); the attackers play "
    "the softmax of their logits (the clone of the rule's mixed headings), the defenders the argmax"
)
_BC_BR_NOTE = (
    "as `maddpg_tuned_bc`, but the defenders' actor copied from Table 2 never changes (as `maddpg_tuned_br`): does "
    "reinforcement learning improve the cloned rule attackers against fixed defenders?"
)
_PG_BR_NOTE = f"as `maddpg_tuned_br` (Table 2 defenders frozen, attackers from scratch), but {SHAPED.note}"
_TUNED_NOTE = "zoo_configs/teams.yml: the tuned defenders' MADDPG configuration (zoo_configs/maddpg.yml) for both teams"

#: The tuned family, one line a row (in table order); a new variant is one more line.
RECIPES: tuple[Recipe, ...] = (
    Recipe(COLD_DEFENDERS, note=_TUNED_NOTE),
    Recipe(WARM, note=_WARM_NOTE),
    Recipe(WARM, reward=BONUS, note=_BONUS_NOTE),
    Recipe(FROZEN, reward=BONUS, note=_BR_NOTE),
    Recipe(WARM, reward=BONUS, mixing=RULE_MIX, note=_MIX_NOTE),
    Recipe(WARM, _CLONED, BONUS, note=_BC_NOTE),
    Recipe(FROZEN, _CLONED, BONUS, note=_BC_BR_NOTE),
    Recipe(FROZEN, reward=SHAPED, note=_PG_BR_NOTE),
    Recipe(WARM, reward=SHAPED, base="maddpg_tuned_warm_ab"),
    Recipe(FROZEN, _CLONED, SHAPED, base="maddpg_tuned_bc_br"),
    Recipe(WARM, _CLONED, SHAPED, base="maddpg_tuned_bc"),
    Recipe(FROZEN, reward=SHAPED, terms=(MASK,), base="maddpg_tuned_pg_br"),
    Recipe(FROZEN, _CLONED, SHAPED, (MASK,), base="maddpg_tuned_bc_pg_br"),
    Recipe(WARM, reward=SHAPED, terms=(MASK,), base="maddpg_tuned_pg"),
    Recipe(WARM, _CLONED, SHAPED, (MASK,), base="maddpg_tuned_bc_pg"),
    Recipe(FROZEN, _CLONED, SHAPED, _QF, base="maddpg_tuned_bc_pg_br"),
    Recipe(WARM, _CLONED, SHAPED, _QF, base="maddpg_tuned_bc_pg"),
    Recipe(FULLY_WARM, _CLONED, SHAPED, _QF, base="maddpg_tuned_qf"),
    Recipe(FULLY_WARM, reward=SHAPED, base="maddpg_tuned_pg"),
    Recipe(FROZEN, _EV, SHAPED, _QF, base="maddpg_tuned_qf_br"),
    Recipe(FULLY_WARM, _EV, SHAPED, _QF, base="maddpg_tuned_qf_fw"),
    Recipe(FROZEN, _EVC, SHAPED, _QF, base="maddpg_tuned_ev_br"),
    Recipe(FULLY_WARM, _EVC, SHAPED, _QF, base="maddpg_tuned_ev_fw"),
)


def team_rows(recipes: tuple[Recipe, ...]) -> dict[str, GridRow]:
    """
    :return: name -> row: the paper's rows, then one per recipe
    :raises ValueError: if two recipes make the same name
    """
    by_name: dict[str, Recipe] = {}
    for recipe in recipes:
        if recipe.name in by_name:
            raise ValueError(f"two recipes make the row {recipe.name!r}: {by_name[recipe.name]} and {recipe}")
        by_name[recipe.name] = recipe
    return {**{row.name: row for row in PAPER_ROWS}, **{name: recipe.row(by_name) for name, recipe in by_name.items()}}


#: Learned-attacker rows: method name -> row, in table order.
TEAM_ROWS: dict[str, GridRow] = team_rows(RECIPES)
#: Rows whose defenders' actor starts from a Table 2 run of the same scenario and seed: row -> that Table 2 method
#: (also the row's rule-attacker row).
WARM_STARTS: dict[str, str] = {r.name: r.defenders.warm_from for r in RECIPES if r.defenders.warm_from is not None}
TABLE3_METHODS: tuple[str, ...] = ("ddpg", "maddpg")
