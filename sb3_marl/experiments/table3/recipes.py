"""
A Table 3 row as a recipe of orthogonal parts, the tuned team configuration (``zoo_configs/teams.yml``) changed by:

- how the defenders start (:class:`DefenderStart`): cold, warm from a Table 2 run (actor copied, critic warm-up),
  fully warm (actor and critic copied) or frozen (the Table 2 actor never changes);
- how the attackers start (:class:`AttackerStart`): cold, or cloned from a scripted policy with a fit of a size;
- the attackers' reward terms (:class:`Reward`): none, the mirror of the defenders' event bonus, or the bonus and
  potential-based shaping (its discount filled from the attackers' own gamma, ``auto``);
- extra terms of the attackers' actor loss (:class:`Term`): the active-agent mask, Q-filtered cloning towards the
  attackers' prior;
- opponent mixing (:class:`Mixing`): scripted attackers in some env copies.

The row's name, its config label, its overrides and (with a ``base`` row) its note are generated from the parts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from sb3_marl.common.shaping_discount import AUTO
from sb3_marl.experiments.core.grid import GridRow

#: The family of the recipes: the tuned MADDPG for both teams.
BASE_NAME = "maddpg_tuned"


@dataclass(frozen=True)
class Part:
    """
    :param token: its word in the row's name (empty: none)
    :param label: its words in the row's config label (empty: none)
    :param hyperparams: the ``-params`` overrides it adds (``<team>.<key>``)
    :param env_kwargs: the env options it adds
    :param note: what it changes, for the note of a row that differs from its base by this part
    """

    token: str = ""
    label: str = ""
    hyperparams: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    note: str = ""


@dataclass(frozen=True)
class DefenderStart(Part):
    """
    :param warm_from: the Table 2 method whose final actor of the same scenario and seed the defenders start from
        (None: from scratch); also the row's rule-attacker row
    """

    warm_from: str | None = None


@dataclass(frozen=True)
class CloneFit(Part):
    """The size of a clone's fit: its actor, data and Adam steps (``label``: its adverb, e.g. ``closely``)."""


@dataclass(frozen=True)
class Prior(Part):
    """A scripted policy the attackers are cloned from and pulled towards (``label``: ``from <policy>``)."""

    policy: str = "rule"


@dataclass(frozen=True)
class AttackerStart:
    """
    :param prior: the scripted policy the attackers' actor is cloned from (None: from scratch)
    :param fit: the size of the fit
    """

    prior: Prior | None = None
    fit: CloneFit | None = None

    @property
    def token(self) -> str:
        """``bc`` (rule), ``ev`` (evasive), with ``c`` for a close fit; empty from scratch"""
        return "" if self.prior is None else self.prior.token + (self.fit.token if self.fit is not None else "")

    @property
    def adjective(self) -> str:
        """``cloned``, ``cloned from evasive``, ``closely cloned from evasive``; empty from scratch"""
        if self.prior is None:
            return ""
        words = [self.fit.label if self.fit is not None else "", "cloned", self.prior.label]
        return " ".join(word for word in words if word)

    @property
    def hyperparams(self) -> dict[str, Any]:
        """The clone's overrides: its policy, the fit's size"""
        if self.prior is None:
            return {}
        return {"attacker.clone_policy": self.prior.policy, **(self.fit.hyperparams if self.fit is not None else {})}


@dataclass(frozen=True)
class Reward(Part):
    """The attackers' reward terms (``label``: the words of a bonus alone; ``adjective``: of shaped attackers)."""

    adjective: str = ""


@dataclass(frozen=True)
class Term(Part):
    """
    An extra term of the attackers' actor loss (``label``: its adjective, e.g. ``masked``).

    :param pulls_to_prior: the term pulls the actor towards the attackers' prior (``bc_policy``; ``{prior}`` in its
        note is that policy)
    """

    pulls_to_prior: bool = False

    def overrides(self, prior: Prior | None) -> dict[str, Any]:
        """:return: its overrides (a term that pulls towards the attackers' prior names it)"""
        if not self.pulls_to_prior:
            return dict(self.hyperparams)
        if prior is None:
            raise ValueError(f"the {self.label} term pulls towards the attackers' prior: the attackers must be cloned")
        return {"attacker.bc_policy": prior.policy, **self.hyperparams}


@dataclass(frozen=True)
class Mixing(Part):
    """Opponent mixing: scripted attackers in some env copies."""


def _and(words: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``"""
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} and {words[-1]}"


@dataclass(frozen=True)
class Recipe:
    """
    One Table 3 row of the tuned family: its parts, and how its note reads.

    :param defenders: how the defenders start
    :param attackers: how the attackers start
    :param reward: the attackers' reward terms
    :param terms: extra terms of the attackers' actor loss
    :param mixing: opponent mixing (None: the learned attackers play every copy)
    :param base: the row the note compares this one with (``as `<base>`, but <the notes of the parts that differ>``)
    :param note: the note itself (instead of one made from ``base``)
    """

    defenders: DefenderStart
    attackers: AttackerStart = AttackerStart()
    reward: Reward = Reward()
    terms: tuple[Term, ...] = ()
    mixing: Mixing | None = None
    base: str | None = None
    note: str | None = None

    @property
    def frozen(self) -> bool:
        """The defenders never change: the attackers learn a best response (``_br``)."""
        return self.defenders.token == "br"

    @property
    def warm(self) -> bool:
        """The defenders' actor starts from Table 2 and goes on learning after a critic warm-up (no word in names)."""
        return self.defenders.token == "" and self.defenders.warm_from is not None

    @property
    def bonus_alone(self) -> bool:
        """The attackers' only change is a reward bonus (written in the name and the label beside ``warm`` only)."""
        return self.attacker_token() == self.reward.token != "" and not self.reward.adjective

    def attacker_token(self) -> str:
        """The attackers' word in the name: the most specific of their parts (a Q-filter names its prior)."""
        clone = self.attackers.token
        if any(term.pulls_to_prior for term in self.terms):
            return "qf" if clone == "bc" else clone  # cloning and Q-filtering towards the same prior
        shaped = self.reward.token if self.reward.adjective else ""
        mixing = self.mixing.token if self.mixing is not None else ""
        for token in (*(term.token for term in self.terms), shaped, mixing):
            if token:
                return f"{clone}_{token}" if clone else token
        return clone or self.reward.token

    @property
    def name(self) -> str:
        """``maddpg_tuned[_<attackers>][_<defenders>]`` (the first warm rows: ``maddpg_tuned_warm[_ab]``)"""
        attackers = self.attacker_token()
        if self.warm:
            words = ["warm", attackers] if self.bonus_alone or not attackers else [attackers]
        else:
            attackers = "" if self.bonus_alone else attackers
            words = [attackers, self.defenders.token if attackers or self.defenders.token != "cold" else ""]
        return "_".join(word for word in (BASE_NAME, *words) if word)

    @property
    def config(self) -> str:
        """The config label: ``tuned[, <defenders>][, attacker bonus][, attackers <adjectives>][, ...][, best response]``"""
        words = ["tuned"]
        if self.defenders.label and not self.frozen:
            words.append(self.defenders.label)
        if self.reward.label and self.warm:
            words.append(self.reward.label)
        adjectives = [self.attackers.adjective, self.reward.adjective, *(term.label for term in self.terms)]
        adjectives = [word for word in adjectives if word]
        if adjectives:
            words.append(f"attackers {_and(adjectives)}")
        if self.mixing is not None:
            words.append(self.mixing.label)
        if self.frozen:
            words.append(self.defenders.label if adjectives else f"attackers' {self.defenders.label}")
        return ", ".join(words)

    @property
    def hyperparams(self) -> dict[str, Any]:
        """The ``-params`` overrides: the defenders', the attackers' start, the mixing, the loss terms"""
        out = {**self.defenders.hyperparams, **self.attackers.hyperparams}
        if self.mixing is not None:
            out.update(self.mixing.hyperparams)
        for term in self.terms:
            out.update(term.overrides(self.attackers.prior))
        return out

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env options: the attackers' reward terms"""
        return dict(self.reward.env_kwargs)

    def changes(self, base: Recipe) -> list[str]:
        """:return: the notes of the parts in which this recipe differs from ``base``"""
        notes = []
        if self.defenders != base.defenders:
            notes.append(self.defenders.note)
        prior, base_prior = self.attackers.prior, base.attackers.prior
        if prior != base_prior and prior is not None:
            notes.append(prior.note)
        if self.attackers.fit != base.attackers.fit and self.attackers.fit is not None:
            notes.append(self.attackers.fit.note)
        if self.reward != base.reward:
            notes.append(self.reward.note)
        policy = prior.policy if prior is not None else ""
        notes += [term.note.format(prior=policy) for term in self.terms if term not in base.terms]
        if self.mixing != base.mixing and self.mixing is not None:
            notes.append(self.mixing.note)
        return [note for note in notes if note]

    def row(self, recipes: Mapping[str, Recipe]) -> GridRow:
        """
        :param recipes: name -> recipe, holding this recipe's base
        :return: the Table 3 row
        """
        note = self.note
        if note is None:
            if self.base is None:
                raise ValueError(f"{self.name}: a recipe needs a note or a base row to compare it with")
            note = f"as `{self.base}`, but {'; and '.join(self.changes(recipes[self.base]))}"
        return GridRow(self.name, "MADDPG", "teams", self.config, self.hyperparams, self.env_kwargs, note)


def shaping(bonus: float) -> dict[str, Any]:
    """:return: the env options of shaped attackers: the bonus, and the shaping discount filled from their gamma"""
    return {"attacker_event_bonus": bonus, "attacker_shaping_gamma": AUTO}
