"""The field-driven reader of team-training keys (:mod:`sb3_marl.teams.knobs`): a new key is one dataclass field."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from sb3_marl.config import ConfigError
from sb3_marl.teams.knobs import knob, knob_names, plain_knobs, read_knobs
from sb3_marl.teams.schema import TEAM_KEYS, TEAMS_TOP_KEYS

WHERE = "teams.yml: block 'x'"


@dataclass(frozen=True)
class Noise:
    """A part: present when one of its keys is given."""

    noise_policy: str = knob("a noise name")
    noise_scale: float = knob("its scale", default=0.1)
    noise_steps: int | None = knob("its length", default=None, minimum=1)


@dataclass(frozen=True, kw_only=True)
class Toy:
    """A run of two plain keys and one part."""

    size: int = knob("a size", minimum=2)
    shuffle: bool = knob("shuffle", default=False)
    noise: Noise | None = None


def test_a_new_key_is_one_field() -> None:
    """Keys come from the fields (a part's included, in order); values are checked by type; a part is built when one
    of its keys is given; the flat plain form leaves out None and false flags."""
    assert knob_names(Toy) == ("size", "shuffle", "noise_policy", "noise_scale", "noise_steps")
    toy = Toy(**read_knobs(Toy, {"size": "4", "noise_policy": "gauss", "other": 1}, WHERE))
    assert toy == Toy(size=4, noise=Noise("gauss"))
    assert plain_knobs(toy) == {"size": 4, "noise_policy": "gauss", "noise_scale": 0.1}
    assert Toy(**read_knobs(Toy, {"size": 2, "shuffle": False}, WHERE)).noise is None


@pytest.mark.parametrize(
    ("block", "message"),
    [
        ({}, r"^teams\.yml: block 'x': missing required key 'size' \(a size\)$"),
        ({"size": 1}, r"^teams\.yml: block 'x', key 'size': must be >= 2, got 1$"),
        ({"size": 2, "shuffle": "yes"}, r"^teams\.yml: block 'x': shuffle must be true or false, got 'yes'$"),
        ({"size": 2, "noise_scale": 1.0}, r"^teams\.yml: block 'x': noise_scale needs noise_policy: a noise name, got None$"),
        (
            {"size": 2, "noise_scale": 1.0, "noise_steps": 3},
            r"^teams\.yml: block 'x': noise_scale and noise_steps need noise_policy: a noise name, got None$",
        ),
        ({"size": 2, "noise_policy": ""}, r"^teams\.yml: block 'x': noise_policy must be a noise name, got ''$"),
        ({"size": 2, "noise_policy": "g", "noise_steps": 0}, r"^teams\.yml: block 'x', key 'noise_steps': must be >= 1"),
    ],
)
def test_errors_name_the_key_and_what_it_must_be(block: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        read_knobs(Toy, block, WHERE)


def test_the_team_schema_keys() -> None:
    """The keys of teams.yml, read from the schema's dataclasses."""
    assert TEAMS_TOP_KEYS == ("n_envs", "n_timesteps", "env_kwargs", "teams")
    assert TEAM_KEYS == (
        *("algo", "init_actor_from", "init_critic", "clone_policy", "clone_steps", "clone_gradient_steps"),
        *("scripted_policy", "scripted_copies", "frozen"),
    )
